"""Regenerates tests/data/slspy_rfd_example.npz: SLSpy's state_fdbk_rfd_example plant (a 10-state random
chain, rho = 0.8, np.random.seed(0), every state actuated) as A, B, and SLSpy's own two-stage RFD results
with FIR horizon 15: for each case (centralized, and SLSpy's d-localized constraint act_delay = 1,
comm_speed = 2, d = 3, which is our locality 2) and lambda, the penalized optimum (H2 + lambda * penalty,
SLSpy's getOptimalObjectiveValue), the actuators getActs_RFD keeps and the H2 cost re-solved with them.
The example's GUROBI is not installed; cvxpy's Clarabel solves the same problems.

SLSpy (GPL-3.0) is run from the snapshot in ../shared/peers/SLSpy (or SLSPY=...), never copied; the stored
numbers let a fresh clone without the snapshot check ours (tests/synthesis/test_rfd_peer.py, which also
runs this script live when the snapshot is there). The last line printed is JSON: the stored cases.

Usage: python benchmarks/store_slspy_rfd.py [--out FILE.npz] [--slspy DIR]
"""

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

from _slspy import add_slspy_argument, import_slspy

ROOT = Path(__file__).resolve().parents[1]
# (case, lambda): the centralized lambda = 10 keeps 3 actuators by SLSpy's M(1) rule (7 by our all-k rule);
# the localized ones keep all 10 and 8
CASES = (("central", 10.0), ("local", 0.1), ("local", 1.0))
HORIZON = 15


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "tests" / "data" / "slspy_rfd_example.npz"))
    add_slspy_argument(parser)
    args = parser.parse_args()
    slspy = import_slspy(args.slspy)
    import cvxpy as cp
    model = slspy.LTI_System(Nx=10, Nw=10)
    np.random.seed(0)
    slspy.generate_random_chain(system_model=model, rho=0.8, actuator_density=1)
    slspy.generate_BCD_and_zero_initialization(model)
    results = []
    for case, lam in CASES:
        synthesizer = slspy.SLS(FIR_horizon=HORIZON)
        synthesizer.getSolver().setOptions(solver=cp.CLARABEL)
        if case == "local":
            synthesizer << slspy.SLS_Cons_dLocalized(act_delay=1, comm_speed=2, d=3)
        h2, rfd = slspy.SLS_Obj_H2(), slspy.SLS_Obj_RFD()
        synthesizer << model << h2
        rfd._rfd_coeff = lam
        synthesizer += rfd
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            synthesizer.synthesizeControllerModel()
        penalized = float(synthesizer.getOptimalObjectiveValue())
        kept = [int(i) for i in rfd.getActs_RFD()]
        synthesizer << model.updateActuation(new_act_ids=kept) << h2
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            synthesizer.synthesizeControllerModel()
        results.append({"case": case, "lambda": lam, "penalized": penalized, "kept": kept,
                        "final": float(synthesizer.getOptimalObjectiveValue())})
    kept = np.zeros((len(results), model._Nu), dtype=bool)
    for row, r in enumerate(results):
        kept[row, r["kept"]] = True
    np.savez(args.out, A=np.asarray(model._A, float), B=np.asarray(model._B2, float), horizon=HORIZON,
             case=np.array([r["case"] for r in results]), lam=np.array([r["lambda"] for r in results]),
             penalized=np.array([r["penalized"] for r in results]), kept=kept,
             final=np.array([r["final"] for r in results]))
    for r in results:
        print(f"SLSpy RFD {r['case']:<7} lambda {r['lambda']:<5g} penalized {r['penalized']:.9f} kept {r['kept']} "
              f"final H2 {r['final']:.9f}")
    print(f"stored in {args.out}")
    print(json.dumps(results))


if __name__ == "__main__":
    main()
