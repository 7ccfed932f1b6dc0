"""Regenerates tests/data/slspy_output_feedback_example.npz: SLSpy's output_fdbk_example plant (a
10-state doubly stochastic chain, rho = 1, alpha = 0.2, every state actuated and sensed) as A, B, C and
SLSpy's own optimal cost for FIR T = 20 with its LQ objective. SLSpy (GPL-3.0) is run from the snapshot
in ../shared/peers/SLSpy (or SLSPY=...), never copied; the stored numbers let a fresh clone without the
snapshot check our cost against the peer's (tests/synthesis/test_output_feedback.py).

The one place that runs SLSpy's example: benchmarks/output_feedback_peer.py times it as a whole process
(--n N --out FILE) and tests/synthesis/test_output_feedback.py runs it live when the snapshot is there.
The last line printed is JSON: {"cost": SLSpy's optimal cost}.

Usage: python benchmarks/store_slspy_reference.py [--n 10] [--out FILE.npz] [--slspy DIR]
"""

import argparse
import json
from pathlib import Path

import numpy as np

from _slspy import add_slspy_argument, import_slspy

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "tests" / "data" / "slspy_output_feedback_example.npz"))
    parser.add_argument("--n", type=int, default=10, help="states of the chain (SLSpy's example: 10)")
    add_slspy_argument(parser)
    args = parser.parse_args()
    slspy = import_slspy(args.slspy)
    n = args.n
    model = slspy.LTI_System(Nx=n, Ny=n, Nw=n, state_feedback=False)
    slspy.generate_doubly_stochastic_chain(system_model=model, rho=1, actuator_density=1, alpha=0.2)
    slspy.generate_BCD_and_zero_initialization(model)
    peer = slspy.SLS(system_model=model, FIR_horizon=20, state_feedback=False)
    peer << slspy.SLS_Obj_LQ()
    peer.synthesizeControllerModel()
    cost = float(peer.getOptimalObjectiveValue())
    np.savez(args.out, A=np.asarray(model._A, float), B=np.asarray(model._B2, float),
             C=np.asarray(model._C2, float), horizon=20, slspy_cost=cost)
    print(f"SLSpy output_fdbk_example (n = {n}, FIR T = 20): cost {cost!r}; stored in {args.out}")
    print(json.dumps({"cost": cost}))


if __name__ == "__main__":
    main()
