"""Regenerates tests/data/slspy_rfd_combos.npz: SLSpy's two-stage RFD (SLS_Obj_RFD added to another objective,
getActs_RFD's kept actuators, the design re-solved with them) combined with what its users asked for: the H-inf
and L1 objectives (SLS_Obj_HInf, SLS_Obj_L1, FIR) and approximate localization (SLS_Obj_H2 with
SLS_Cons_ApproxdLocalized, act_delay 1, comm_speed 2, d = 3 in its convention: our locality 2, Delta(T) bounded:
our truncated design). The plant is its state_fdbk_rfd_example's (10-state random chain, rho = 0.8,
np.random.seed(0), every state actuated), FIR_horizon 10. Stored per case: SLSpy's penalized optimum
(getOptimalObjectiveValue), the kept actuators and the re-solved optimum. Clarabel (installed with cvxpy) with
tolerances 1e-10 solves SLSpy's problems (its examples name GUROBI).

SLSpy (GPL-3.0) is run from the snapshot in ../shared/peers/SLSpy (or SLSPY=...), never copied; the live test and
its twin are tests/synthesis/test_rfd_combos.py. The last line printed is JSON: the stored cases.

Usage: python benchmarks/store_slspy_rfd_combos.py [--out FILE.npz] [--slspy DIR]
"""

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from _slspy import add_slspy_argument, import_slspy

ROOT = Path(__file__).resolve().parents[1]
HORIZON = 10
ROB_COEFF = 30.0
# (objective, lambda)
CASES = (("hinf", 0.3), ("l1", 0.3), ("approx", 3.0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "tests" / "data" / "slspy_rfd_combos.npz"))
    add_slspy_argument(parser)
    args = parser.parse_args()
    slspy = import_slspy(args.slspy)
    import cvxpy as cp
    model = slspy.LTI_System(Nx=10, Nw=10)
    np.random.seed(0)
    slspy.generate_random_chain(system_model=model, rho=0.8, actuator_density=1)
    slspy.generate_BCD_and_zero_initialization(model)
    results = []

    def solve(model, objective, lam=None):
        solver = slspy.SLS_Sol_CVX(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
        peer = slspy.SLS(system_model=model, FIR_horizon=HORIZON, solver=solver)
        peer << {"hinf": slspy.SLS_Obj_HInf, "l1": slspy.SLS_Obj_L1, "approx": slspy.SLS_Obj_H2}[objective]()
        if objective == "approx":
            peer << slspy.SLS_Cons_ApproxdLocalized(act_delay=1, comm_speed=2, d=3, rob_coeff=ROB_COEFF)
        rfd = None
        if lam is not None:
            rfd = slspy.SLS_Obj_RFD(rfd_coeff=lam)
            peer += rfd
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if peer.synthesizeControllerModel() is None:
                sys.exit(f"SLSpy found no controller ({objective}, lambda {lam})")
        if peer.get_SLS_Problem().status != "optimal":
            sys.exit(f"SLSpy's problem ended with status {peer.get_SLS_Problem().status}")
        return float(peer.getOptimalObjectiveValue()), (None if rfd is None else [int(i) for i in rfd.getActs_RFD()])

    full_B = np.asarray(model._B2, float).copy()
    for objective, lam in CASES:
        penalized, kept = solve(model, objective, lam)
        final, _ = solve(model.updateActuation(new_act_ids=kept), objective)
        results.append({"objective": objective, "lambda": lam, "penalized": penalized, "kept": kept, "final": final})
    kept = np.zeros((len(results), full_B.shape[1]), dtype=bool)
    for row, r in enumerate(results):
        kept[row, r["kept"]] = True
    np.savez(args.out, A=np.asarray(model._A, float), B=full_B, horizon=HORIZON, rob_coeff=ROB_COEFF,
             objective=np.array([r["objective"] for r in results]), lam=np.array([r["lambda"] for r in results]),
             penalized=np.array([r["penalized"] for r in results]), kept=kept,
             final=np.array([r["final"] for r in results]))
    for r in results:
        print(f"SLSpy RFD + {r['objective']:<6} lambda {r['lambda']:<5g} penalized {r['penalized']:.9f} kept {r['kept']} "
              f"final {r['final']:.9f}")
    print(f"stored in {args.out}")
    print(json.dumps(results))


if __name__ == "__main__":
    main()
