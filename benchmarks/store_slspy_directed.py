"""Regenerates tests/data/slspy_directed_chain.npz: SLSpy's d-localized state-feedback SLS on a directed chain
(a disturbance at node j reaches only the nodes downstream of it, A[i, j] != 0 only for i = j, j + 1), the
peer case for `synthesis.locality_graph = "directed"` (DESIGN.md section 2). SLSpy counts hops along A's
couplings (powers of |A| > 0), so its d-localization equals our directed locality; our default, hops on the
undirected topology, lets a column use upstream responses that SLSpy forbids.

Two plants, each an 6-node chain with A = 0.9 I + 0.6 (subdiagonal) and H2 weights Q = R_u = I, FIR horizon
10, SLSpy's SLS_Cons_dLocalized(act_delay 0, comm_speed 1, d) for d = 2, 3 (our locality 1, 2):
- "all": every node actuated (B = I): SLSpy's optimal H2 cost, which our directed design equals;
- "even": actuators at nodes 0, 2, 4: SLSpy's problem is infeasible (an unactuated node's own state can be
  cancelled only from upstream), as is our directed one, while our undirected one is solved.
The example's GUROBI is not installed; cvxpy's Clarabel solves the same problems (tolerances 1e-10).

SLSpy (GPL-3.0) is run from the snapshot in ../shared/peers/SLSpy (or SLSPY=...), never copied; the stored
numbers let a fresh clone without the snapshot check ours (tests/synthesis/test_directed_locality.py, which
also runs this script live when the snapshot is there). The last line printed is JSON: the stored cases.

Usage: python benchmarks/store_slspy_directed.py [--out FILE.npz] [--slspy DIR]
"""

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

from _slspy import add_slspy_argument, import_slspy

ROOT = Path(__file__).resolve().parents[1]
NODES, HORIZON, SLSPY_D = 6, 10, (2, 3)
ACTUATED = {"all": tuple(range(NODES)), "even": tuple(range(0, NODES, 2))}


def directed_chain(actuated) -> tuple[np.ndarray, np.ndarray]:
    """A = 0.9 I + 0.6 (subdiagonal): node j drives node j + 1 only; B[node, p] = 1 at each actuated node."""
    A = 0.9 * np.eye(NODES) + 0.6 * np.eye(NODES, k=-1)
    B = np.zeros((NODES, len(actuated)))
    B[list(actuated), np.arange(len(actuated))] = 1.0
    return A, B


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "tests" / "data" / "slspy_directed_chain.npz"))
    add_slspy_argument(parser)
    args = parser.parse_args()
    slspy = import_slspy(args.slspy)
    import cvxpy as cp
    results = []
    for case, actuated in ACTUATED.items():
        A, B = directed_chain(actuated)
        for d in SLSPY_D:
            model = slspy.LTI_System(Nx=NODES, Nw=NODES, Nu=len(actuated))
            model._A, model._B2 = A.copy(), B.copy()
            slspy.generate_BCD_and_zero_initialization(model)
            solver = slspy.SLS_Sol_CVX(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
            peer = slspy.SLS(system_model=model, FIR_horizon=HORIZON, solver=solver)
            peer << slspy.SLS_Obj_H2()
            peer << slspy.SLS_Cons_dLocalized(act_delay=0, comm_speed=1, d=d)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                found = peer.synthesizeControllerModel() is not None
            status = str(peer.get_SLS_Problem().status)
            cost = float(peer.getOptimalObjectiveValue()) if found and status == "optimal" else float("nan")
            results.append({"case": case, "slspy_d": d, "status": status, "cost": cost})
    np.savez(args.out, nodes=NODES, horizon=HORIZON, case=np.array([r["case"] for r in results]),
             slspy_d=np.array([r["slspy_d"] for r in results]), status=np.array([r["status"] for r in results]),
             cost=np.array([r["cost"] for r in results]))
    for r in results:
        print(f"SLSpy directed chain {r['case']:<5} d = {r['slspy_d']} (our locality {r['slspy_d'] - 1}): "
              f"{r['status']}, H2 {r['cost']!r}")
    print(f"stored in {args.out}")
    print(json.dumps(results))


if __name__ == "__main__":
    main()
