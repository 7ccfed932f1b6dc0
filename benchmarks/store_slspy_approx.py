"""Regenerates tests/data/slspy_approx_localized_example.npz: the approximately localized design of SLSpy's
state_fdbk_example (step 3: a 10-state doubly stochastic chain, rho = 1, alpha = 0.2, every state actuated,
FIR_horizon 20, SLS_Obj_H2, SLS_Cons_ApproxdLocalized with act_delay 1, comm_speed 1, d 3 and rob_coeff
1e4) as A, B and SLSpy's own optimal objective (H2 + rob_coeff gamma) and gamma. SLSpy (GPL-3.0) is run from
the snapshot in ../shared/peers/SLSpy (or SLSPY=...), never copied. Its default solver call names no solver;
here it is given Clarabel (installed with cvxpy; SLSpy's examples were written for GUROBI) with tolerances
of 1e-10, so that its optimum is accurate to far better than the 1e-6 the comparison asks.

The conventions (DESIGN.md section 3): SLSpy's d = 3 is our locality d = 2 (it writes d + 1), act_delay and
comm_speed are the same numbers, its Q = C1'C1 = I and R_u = D12'D12 = I; its Delta(T) = -(A R(T) + B M(T))
is bounded, not forced to zero, which is our truncated (fir = false) design. The live test and its twin
are tests/synthesis/test_approx_local_peer.py. The last line printed is JSON: {"objective": .., "gamma": ..}.

Usage: python benchmarks/store_slspy_approx.py [--out FILE.npz] [--slspy DIR]
"""

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from _slspy import add_slspy_argument, import_slspy

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = {"n": 10, "horizon": 20, "act_delay": 1, "comm_speed": 1, "slspy_d": 3, "rob_coeff": 1e4}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "tests" / "data" / "slspy_approx_localized_example.npz"))
    add_slspy_argument(parser)
    args = parser.parse_args()
    slspy = import_slspy(args.slspy)
    import cvxpy as cp
    ex = EXAMPLE
    model = slspy.LTI_System(Nx=ex["n"], Nw=ex["n"])
    slspy.generate_doubly_stochastic_chain(system_model=model, rho=1, actuator_density=1, alpha=0.2)
    slspy.generate_BCD_and_zero_initialization(model)
    solver = slspy.SLS_Sol_CVX(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    peer = slspy.SLS(system_model=model, FIR_horizon=ex["horizon"], solver=solver)
    peer << slspy.SLS_Obj_H2()
    approx = slspy.SLS_Cons_ApproxdLocalized(act_delay=ex["act_delay"], comm_speed=ex["comm_speed"], d=ex["slspy_d"],
                                             rob_coeff=ex["rob_coeff"])
    peer << approx
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if peer.synthesizeControllerModel() is None:
            sys.exit("SLSpy found no controller")
    status = peer.get_SLS_Problem().status
    if status != "optimal":
        sys.exit(f"SLSpy's problem ended with status {status}")
    objective = float(peer.getOptimalObjectiveValue())
    gamma = float(np.ravel(approx.getStabilityMargin())[0])
    np.savez(args.out, A=np.asarray(model._A, float), B=np.asarray(model._B2, float), horizon=ex["horizon"],
             act_delay=ex["act_delay"], comm_speed=ex["comm_speed"], slspy_d=ex["slspy_d"],
             rob_coeff=ex["rob_coeff"], slspy_objective=objective, slspy_gamma=gamma)
    print(f"SLSpy state_fdbk_example, approximately localized (n = {ex['n']}, T = {ex['horizon']}, d = "
          f"{ex['slspy_d']} in its convention, rob_coeff {ex['rob_coeff']:g}): objective {objective!r}, "
          f"gamma {gamma!r}; stored in {args.out}")
    print(json.dumps({"objective": objective, "gamma": gamma}))


if __name__ == "__main__":
    main()
