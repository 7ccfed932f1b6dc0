"""The independent dense cvxpy formulation of output feedback (conventions section 9): the same problem
written as cvxpy matrix expressions and solved by Clarabel, sharing no assembly code with the sparse KKT
path, so the two check each other (small plants only)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError, SolverError
from mesocircuit.synthesis.outfb.kkt import KKTInfeasible
from mesocircuit.synthesis.outfb.measurement import Measurement
from mesocircuit.synthesis.outfb.qp import FAMILIES, OutputFeedbackSupports
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["solve_cvxpy", "CVXPY_MAX_STATES"]

# the dense cvxpy formulation holds (T + 1) n x n expressions per map: refuse it above this many states
CVXPY_MAX_STATES = 200


def solve_cvxpy(plant: Plant, problem: SynthesisProblem, meas: Measurement, sup: OutputFeedbackSupports,
                Q, Ru) -> tuple[dict, str]:
    """Section 9 written directly as cvxpy matrix expressions (one dense variable per map and k, entries
    outside the support fixed to 0) and solved by Clarabel: a formulation that shares no assembly code
    with the KKT path, so the two check each other."""
    import cvxpy as cp

    n, m, p, T = plant.n_states, plant.n_inputs, meas.n_sensors, problem.T
    if n > CVXPY_MAX_STATES:
        raise InputError(f"the dense cvxpy formulation is for small plants (<= {CVXPY_MAX_STATES} states), this one "
                         f"has {n}; use solver 'kkt' (the sparse exact solve)")
    A, B, C = plant.dense_A(), plant.dense_B(), meas.C.toarray()
    shapes = {"R": (n, n), "N": (n, p), "M": (m, n), "L": (m, p)}
    var = {f: [cp.Variable(shapes[f]) for _ in range(T + 1)] for f in FAMILIES}
    cons = []
    for f in FAMILIES:
        for k in range(T + 1):
            outside = ~sup.mask(f, k).toarray()
            if outside.any():
                cons.append(cp.multiply(outside.astype(float), var[f][k]) == 0)
    R, N, M, L = (var[f] for f in FAMILIES)
    cons += [R[1] == np.eye(n), N[1] == B @ L[0], M[1] == L[0] @ C]
    for k in range(1, T):
        cons += [R[k + 1] == A @ R[k] + B @ M[k], N[k + 1] == A @ N[k] + B @ L[k],
                 R[k + 1] == R[k] @ A + N[k] @ C, M[k + 1] == M[k] @ A + L[k] @ C]
    if problem.fir:
        cons += [A @ R[T] + B @ M[T] == 0, A @ N[T] + B @ L[T] == 0, R[T] @ A + N[T] @ C == 0,
                 M[T] @ A + L[T] @ C == 0]
    Qh, Rh = _sqrt_psd(Q.toarray()), _sqrt_psd(Ru.toarray())
    terms = []
    for k in range(T + 1):
        if meas.sigma_w:
            terms += [meas.sigma_w ** 2 * cp.sum_squares(Qh @ R[k]), meas.sigma_w ** 2 * cp.sum_squares(Rh @ M[k])]
        if meas.sigma_v:
            terms += [meas.sigma_v ** 2 * cp.sum_squares(Qh @ N[k]), meas.sigma_v ** 2 * cp.sum_squares(Rh @ L[k])]
    prob = cp.Problem(cp.Minimize(cp.sum(terms)), cons)
    try:
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12, max_iter=500)
    except cp.error.SolverError as exc:
        raise SolverError(f"Clarabel failed on the output-feedback problem: {exc}", status="solver_error") from None
    if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise KKTInfeasible(float("nan"), None)
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise SolverError("the output-feedback problem was not solved", status=str(prob.status))
    out = {}
    for f in FAMILIES:
        elems = []
        for k in range(T + 1):
            mask = sup.mask(f, k)
            rows, cols = mask.nonzero()
            value = var[f][k].value  # None: a map no constraint or cost reads (e.g. L(T) at sigma_v = 0)
            vals = np.zeros(rows.size) if value is None else np.asarray(value)[rows, cols]
            elems.append(sp.csr_array((vals, (rows, cols)), shape=shapes[f]))
        out[f] = tuple(elems)
    return out, str(prob.status)


def _sqrt_psd(W: np.ndarray) -> np.ndarray:
    vals, vecs = np.linalg.eigh((W + W.T) / 2)
    return (vecs * np.sqrt(np.clip(vals, 0, None))) @ vecs.T
