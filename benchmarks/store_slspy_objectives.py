"""Regenerates tests/data/slspy_objectives.npz: the chain plant of SLSpy's state_fdbk_example (a doubly
stochastic chain, rho = 1, alpha = 0.2, every state actuated; 6 states here, the example has 10) as A, B,
and SLSpy's own optimal values of its SLS_Obj_HInf and SLS_Obj_L1 objectives at FIR T = 5, centralized and
d-localized with the example's SLS_Cons_dLocalized(act_delay=1, comm_speed=2, d=3) (our locality 2: the
toolboxes write d + 1). SLSpy (GPL-3.0) is run from the snapshot in ../shared/peers/SLSpy (or SLSPY=...),
never copied; the stored numbers let a fresh clone without the snapshot check ours against the peer's
(tests/synthesis/test_objectives.py, which also runs this script live when the snapshot is there).

SLSpy is told to use Clarabel at a 1e-10 gap (its default picks SCS for the H-inf semidefinite program,
whose 1e-4 accuracy cannot support a 1e-6 comparison); that changes how accurately, not what, it solves.
The sizes are small because SLSpy's H-inf program grows fast: on 2 shared cores the 10-state chain at
T = 20 took it 45 s with Clarabel.

The last line printed is JSON: {"hinf_centralized": value, "hinf_localized": ..., "l1_...": ...}.

Usage: python benchmarks/store_slspy_objectives.py [--n 6] [--horizon 5] [--out FILE.npz] [--slspy DIR]
"""

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

from _slspy import add_slspy_argument, import_slspy

ROOT = Path(__file__).resolve().parents[1]
# the example's SLS_Cons_dLocalized(act_delay=1, comm_speed=2, d=3), and the same in our terms
PEER_LOCALITY = dict(act_delay=1, comm_speed=2, d=3)
OUR_LOCALITY = dict(act_delay=1, comm_speed=2, locality=2)
CASES = tuple(f"{objective}_{where}" for objective in ("hinf", "l1") for where in ("centralized", "localized"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "tests" / "data" / "slspy_objectives.npz"))
    parser.add_argument("--n", type=int, default=6, help="states of the chain (SLSpy's example: 10)")
    parser.add_argument("--horizon", type=int, default=5, help="FIR horizon T (SLSpy's example: 20)")
    add_slspy_argument(parser)
    args = parser.parse_args()
    slspy = import_slspy(args.slspy)
    model = slspy.LTI_System(Nx=args.n, Nw=args.n)
    slspy.generate_doubly_stochastic_chain(system_model=model, rho=1, actuator_density=1, alpha=0.2)
    slspy.generate_BCD_and_zero_initialization(model)
    values = {}
    for case in CASES:
        objective, where = case.split("_")
        peer = slspy.SLS(system_model=model, FIR_horizon=args.horizon)
        peer.getSolver().setOptions(solver="CLARABEL", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
        peer << (slspy.SLS_Obj_HInf() if objective == "hinf" else slspy.SLS_Obj_L1())
        if where == "localized":
            peer << slspy.SLS_Cons_dLocalized(**PEER_LOCALITY)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            peer.synthesizeControllerModel()
        values[case] = float(peer.getOptimalObjectiveValue())
    np.savez(args.out, A=np.asarray(model._A, float), B=np.asarray(model._B2, float), horizon=args.horizon,
             **{f"slspy_{case}": value for case, value in values.items()})
    print(f"SLSpy state_fdbk_example chain (n = {args.n}, FIR T = {args.horizon}): "
          + ", ".join(f"{case} {value!r}" for case, value in values.items()) + f"; stored in {args.out}")
    print(json.dumps(values))


if __name__ == "__main__":
    main()
