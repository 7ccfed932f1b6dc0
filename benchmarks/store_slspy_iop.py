"""Regenerates tests/data/slspy_iop_example.npz: SLSpy's IOP synthesis (`IOP` with `IOP_Obj_H2`, the FIR
input-output parametrization) on open-loop stable plants built here with mesocircuit's own generators
(CASES: a chain and a ring, a few sizes, every node or the even nodes sensed, with and without measurement
noise, one with a locality mask on Y: SLSpy's IOP_Cons_Sparse), the plant truncated to a few taps (far below T, as a useful IOP needs) by SLSpy's truncate_LTI_System_to_LTI_FIR_System. SLSpy's system:
z = [x; u] (C1 = [I; 0], D12 = [0; I]: Q = R_u = I), the noise [w; v] with B1 = [I, 0] and D21 = [0, sigma_v I],
y = C x (D22 = 0). SLSpy solves with cvxpy's default solver; its own problem object (get_IOP_Problem) is
then solved again with Clarabel at tolerances 1e-12, and its variables Y(k) read back.

SLSpy (GPL-3.0) is run from the snapshot in ../shared/peers/SLSpy (or SLSPY=...), never copied; the live test
and its twin on the stored numbers are tests/synthesis/test_iop_peer.py. The last line printed is JSON.

Usage: python benchmarks/store_slspy_iop.py [--out FILE.npz] [--slspy DIR]
"""

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from _slspy import add_slspy_argument, import_slspy

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
# (generator, nodes, spectral radius, actuated, sensed, sigma_v, horizon T, plant taps, locality d or -1)
CASES = (("chain", 4, 0.6, "even", "all", 0.0, 12, 4, -1),
         ("chain", 6, 0.7, "even", "even", 0.1, 15, 4, -1),
         ("ring", 5, 0.8, "all", "all", 0.1, 10, 3, -1),
         ("ring", 6, 0.5, "even", "odd", 0.0, 12, 4, -1),
         ("chain", 6, 0.6, "even", "all", 0.1, 12, 4, 1))


def case_plant(case):
    """The mesocircuit plant and measurement of a CASES row (the live test and the stored twin build the same)."""
    import mesocircuit as mc
    from mesocircuit.synthesis.outfb import measurement

    gen, n, rho, actuated, sensed, sigma_v = case[:6]
    plant = getattr(mc, gen)(n, spectral_radius=rho, actuated=actuated)
    return plant, measurement(plant, sensed, sigma_v=sigma_v, sigma_w=1.0)


def hop_mask(case, actuator_node, sensor_node):
    """SLSpy's IOP_Cons_Sparse mask of Y (m x p) for locality d: hops on the generator's own geometry (a path,
    or a cycle of n nodes), written here from the definition rather than read off mesocircuit."""
    gen, n, d = case[0], case[1], case[8]
    gap = np.abs(actuator_node[:, None] - sensor_node[None, :])
    hops = np.minimum(gap, n - gap) if gen == "ring" else gap
    return (hops <= d).astype(int)


def slspy_iop(slspy, A, B, C, sigma_v, T, taps, mask=None):
    """SLSpy's optimal objective and Y(0..T) for the plant (A, B, C) truncated to `taps` taps, Q = R_u = I,
    noises [w; v], Y restricted to `mask` (IOP_Cons_Sparse) when given."""
    import cvxpy as cp

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    model = slspy.LTI_System(Nx=n, Nw=n + p, Nu=m, Ny=p, Nz=n + m, state_feedback=False)
    model._A, model._B2, model._C2 = A, B, C
    model._B1 = np.hstack([np.eye(n), np.zeros((n, p))])
    model._C1 = np.vstack([np.eye(n), np.zeros((m, n))])
    model._D11 = np.zeros((n + m, n + p))
    model._D12 = np.vstack([np.zeros((n, m)), np.eye(m)])
    model._D21 = np.hstack([np.zeros((p, n)), sigma_v * np.eye(p)])
    model._D22 = np.zeros((p, m))
    fir = slspy.truncate_LTI_System_to_LTI_FIR_System(system=model, FIR_horizon=taps)
    peer = slspy.IOP(system_model=fir, FIR_horizon=T)
    peer << slspy.IOP_Obj_H2()
    if mask is not None:
        peer += slspy.IOP_Cons_Sparse(S=mask)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if peer.synthesizeControllerModel() is None:
            sys.exit("SLSpy found no IOP controller")
        problem = peer.get_IOP_Problem()
        problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    if problem.status != "optimal":
        sys.exit(f"SLSpy's IOP problem ended with status {problem.status}")
    return float(problem.value), np.stack([peer._Y[k].value for k in range(T + 1)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "tests" / "data" / "slspy_iop_example.npz"))
    add_slspy_argument(parser)
    args = parser.parse_args()
    slspy = import_slspy(args.slspy)
    stored, objectives = {}, []
    for i, case in enumerate(CASES):
        plant, meas = case_plant(case)
        A, B, C = (np.asarray(x.toarray(), float) for x in (plant.A, plant.B, meas.C))
        mask = None if case[8] < 0 else hop_mask(case, plant.actuator_node, meas.sensor_node)
        value, Y = slspy_iop(slspy, A, B, C, case[5], case[6], case[7], mask)
        stored.update({f"A{i}": A, f"B{i}": B, f"C{i}": C, f"Y{i}": Y, f"objective{i}": value})
        objectives.append(value)
        print(f"SLSpy IOP on {case[0]}({case[1]}), rho {case[2]}, sensed {case[4]}, sigma_v {case[5]}, T = {case[6]}, "
              f"{case[7]} taps, locality {case[8] if case[8] >= 0 else 'none'}: "
              f"objective {value!r}")
    np.savez(args.out, cases=np.array([list(map(str, c)) for c in CASES]), **stored)
    print(f"stored in {args.out}")
    print(json.dumps({"objective": objectives}))


if __name__ == "__main__":
    main()
