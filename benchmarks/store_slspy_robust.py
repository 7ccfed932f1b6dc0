"""Regenerates tests/data/slspy_robust_example.npz: SLSpy's robust SLS (SLS_Obj_H2 + SLS_Cons_Robust, no
locality) on a plant built here with SLSpy's own generator (an 8-state doubly stochastic chain, rho = 1.2 so that
it is unstable, alpha = 0.3, actuator density 0.5, np.random.seed(3)), FIR_horizon 8, for each coefficient in
COEFFS: SLSpy's optimal objective (H2 + coefficient * gamma) and gamma, with A and B. SLSpy's SLS_Cons_Robust
replaces the achievability constraints with [zI - A, -B][R; M] = I + Delta, ||[Delta(0) .. Delta(T)]||_inf <=
gamma and -Delta(T) = A R(T) + B M(T): our `robust` with fir = false. Clarabel (installed with cvxpy) with
tolerances 1e-10 solves SLSpy's problem (its examples name GUROBI).

SLSpy (GPL-3.0) is run from the snapshot in ../shared/peers/SLSpy (or SLSPY=...), never copied; the live test
and its twin on the stored numbers are tests/synthesis/test_robust_peer.py. The last line printed is JSON.

Usage: python benchmarks/store_slspy_robust.py [--out FILE.npz] [--slspy DIR]
"""

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from _slspy import add_slspy_argument, import_slspy

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = {"n": 8, "horizon": 8, "rho": 1.2, "alpha": 0.3, "actuator_density": 0.5, "seed": 3}
COEFFS = (1.0, 3.0, 100.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "tests" / "data" / "slspy_robust_example.npz"))
    add_slspy_argument(parser)
    args = parser.parse_args()
    slspy = import_slspy(args.slspy)
    import cvxpy as cp
    ex = EXAMPLE
    model = slspy.LTI_System(Nx=ex["n"], Nw=ex["n"])
    np.random.seed(ex["seed"])
    slspy.generate_doubly_stochastic_chain(system_model=model, rho=ex["rho"], actuator_density=ex["actuator_density"],
                                           alpha=ex["alpha"])
    slspy.generate_BCD_and_zero_initialization(model)
    objectives, gammas = [], []
    for coeff in COEFFS:
        solver = slspy.SLS_Sol_CVX(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
        peer = slspy.SLS(system_model=model, FIR_horizon=ex["horizon"], solver=solver)
        peer << slspy.SLS_Obj_H2()
        robust = slspy.SLS_Cons_Robust(gamma_coefficient=coeff)
        peer << robust
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if peer.synthesizeControllerModel() is None:
                sys.exit("SLSpy found no controller")
        status = peer.get_SLS_Problem().status
        if status != "optimal":
            sys.exit(f"SLSpy's problem ended with status {status}")
        objectives.append(float(peer.getOptimalObjectiveValue()))
        gammas.append(float(np.ravel(robust.getStabilityMargin())[0]))
    np.savez(args.out, A=np.asarray(model._A, float), B=np.asarray(model._B2, float), horizon=ex["horizon"],
             coeff=np.array(COEFFS), slspy_objective=np.array(objectives), slspy_gamma=np.array(gammas))
    for c, o, g in zip(COEFFS, objectives, gammas):
        print(f"SLSpy robust SLS (n = {ex['n']}, T = {ex['horizon']}, coefficient {c:g}): objective {o!r}, gamma {g!r}")
    print(f"stored in {args.out}")
    print(json.dumps({"coeff": list(COEFFS), "objective": objectives, "gamma": gammas}))


if __name__ == "__main__":
    main()
