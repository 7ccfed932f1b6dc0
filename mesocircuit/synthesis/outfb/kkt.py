"""The exact solves of output feedback's assembled problem (minimize z' H z subject to C z = b): one sparse
KKT factorization, by Clarabel's supernodal LDL' (solve_sparse) or by the proximal method of multipliers on
one qdldl factorization (solve_kkt), and the infeasibility they report (KKTInfeasible)."""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.synthesis.outfb.qp import QPData

__all__ = ["KKTReport", "KKTInfeasible", "solve_kkt", "solve_sparse"]


@dataclass(frozen=True)
class KKTReport:
    """How the KKT solve converged: proximal-multiplier iterations, the final max |C z - b| and the
    stationarity residual max |2 H z + C' y| (both relative to the data's scale), the regularization."""

    iterations: int
    constraint_residual: float
    stationarity_residual: float
    regularization: float
    factor_time: float
    factor_nnz: int
    backend: str


class KKTInfeasible(Exception):
    """C z = b has no solution (the least-squares residual stays above tolerance)."""

    def __init__(self, residual: float, z: np.ndarray):
        super().__init__(f"constraint residual {residual:.3g}")
        self.residual = residual
        self.z = z


def solve_kkt(qp: QPData, tol: float = 1e-11, max_iter: int = 100, reg: float = 1e-8):
    """minimize z' H z s.t. C z = b by the proximal method of multipliers on the quasi-definite system
    [2H + rho I, C'; C, -rho I] (one sparse LDL' with AMD ordering, qdldl; each iteration one
    back-solve), after scaling every variable to unit weight and every equation to unit max-abs
    coefficient. It converges to the KKT point even when H is singular (sigma_v = 0) or C has redundant
    rows (the row and column constraints overlap). Returns (z, y, KKTReport); raises KKTInfeasible when
    C z = b has no solution (the residual stalls above tolerance)."""
    H, C, b = qp.H, qp.C, qp.b
    nv, ne = C.shape[1], C.shape[0]
    w = H.diagonal()
    # variables with zero weight (sigma_v = 0) keep their units; the others get unit weight
    D = np.where(w > 0, 1.0 / np.sqrt(np.where(w > 0, w, 1.0)), 1.0)
    Cs = sp.csr_array(C @ sp.diags_array(D))
    row_max = np.zeros(ne)
    np.maximum.at(row_max, np.repeat(np.arange(ne), np.diff(Cs.indptr)), np.abs(Cs.data))
    E = 1.0 / np.where(row_max > 0, row_max, 1.0)
    Cs = sp.csr_array(sp.diags_array(E) @ Cs)
    bs = E * b
    Hs = sp.csr_array(sp.diags_array(D) @ H @ sp.diags_array(D))
    rho = delta = reg
    K = sp.block_array([[2.0 * Hs + rho * sp.identity(nv), Cs.T], [Cs, -delta * sp.identity(ne)]], format="csc")
    t0 = time.perf_counter()
    factor, backend, nnz = _factor(K)
    factor_time = time.perf_counter() - t0
    zs, y = np.zeros(nv), np.zeros(ne)
    bnorm = max(1.0, float(np.abs(b).max(initial=0.0)))
    cres = sres = np.inf
    history, costs = [], []
    it = 0
    for it in range(1, max_iter + 1):
        sol = factor(np.concatenate([rho * zs, bs - delta * y]))
        zs, y = sol[:nv], sol[nv:]
        z = D * zs
        cres = float(np.abs(C @ z - b).max(initial=0.0)) / bnorm
        grad = 2.0 * (Hs @ zs) + Cs.T @ y
        sres = float(np.abs(grad).max(initial=0.0)) / max(1.0, float(np.abs(Cs.T @ y).max(initial=0.0)))
        history.append(cres)
        costs.append(float(zs @ (Hs @ zs)))
        settled = len(costs) >= 3 and max(abs(costs[-1] - costs[-2]), abs(costs[-2] - costs[-3])) \
            <= 1e-14 * max(abs(costs[-1]), 1e-300)
        if cres <= tol and (sres <= tol or settled):
            break
        if it >= 8 and cres > 1e-6 and history[-1] > 0.5 * history[-5]:
            raise KKTInfeasible(cres, z)  # stalled well above tolerance: the constraints are inconsistent
    z = D * zs
    if cres > 1e3 * tol:
        raise KKTInfeasible(cres, z)
    return z, y, KKTReport(iterations=it, constraint_residual=cres, stationarity_residual=sres,
                           regularization=rho, factor_time=factor_time, factor_nnz=nnz, backend=backend)


def solve_sparse(qp: QPData, tol: float = 1e-11):
    """The same QP handed to Clarabel as one equality-constrained problem, factored by its supernodal,
    multithreaded LDL' (faer; QDLDL where faer is missing). With no inequality the interior-point
    method needs no iteration: one regularized KKT factorization plus Clarabel's iterative refinement.
    The answer is checked here (max |C z - b|) and raised as KKTInfeasible when it fails."""
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    settings.direct_solve_method = "faer" if _has_faer() else "qdldl"
    t0 = time.perf_counter()
    P = sp.csc_matrix(sp.triu(2.0 * qp.H, format="csc"))
    solver = clarabel.DefaultSolver(P, np.zeros(qp.n_vars), sp.csc_matrix(qp.C), qp.b,
                                    [clarabel.ZeroConeT(qp.C.shape[0])], settings)
    sol = solver.solve()
    elapsed = time.perf_counter() - t0
    z = np.asarray(sol.x, dtype=float)
    bnorm = max(1.0, float(np.abs(qp.b).max(initial=0.0)))
    cres = float(np.abs(qp.C @ z - qp.b).max(initial=0.0)) / bnorm if np.all(np.isfinite(z)) else np.inf
    status = str(sol.status)
    if "Infeasible" in status or cres > 1e3 * tol:
        raise KKTInfeasible(cres, z if np.all(np.isfinite(z)) else np.zeros(qp.n_vars))
    y = np.asarray(sol.z, dtype=float)
    grad = 2.0 * (qp.H @ z) + qp.C.T @ y
    sres = float(np.abs(grad).max(initial=0.0)) / max(1.0, float(np.abs(qp.C.T @ y).max(initial=0.0)))
    return z, y, KKTReport(iterations=int(sol.iterations), constraint_residual=cres, stationarity_residual=sres,
                           regularization=float(settings.static_regularization_constant), factor_time=elapsed,
                           factor_nnz=-1, backend=f"clarabel-{settings.direct_solve_method}")


@functools.lru_cache(maxsize=1)
def _has_faer() -> bool:
    import clarabel

    try:
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.direct_solve_method = "faer"
        solver = clarabel.DefaultSolver(sp.csc_matrix(np.eye(1)), np.zeros(1), sp.csc_matrix(np.eye(1)), np.ones(1),
                                        [clarabel.ZeroConeT(1)], settings)
        solver.solve()
    except BaseException:  # pragma: no cover - a Clarabel build without faer
        return False
    return True


def _factor(K: sp.csc_array):
    """A solve function for the quasi-definite K: qdldl (LDL', AMD ordering; installed with cvxpy),
    else SuperLU with a symmetric fill-reducing ordering."""
    try:
        import qdldl
    except ImportError:  # pragma: no cover - qdldl ships with cvxpy
        qdldl = None
    if qdldl is not None:
        solver = qdldl.Solver(sp.csc_matrix(sp.triu(K, format="csc")))
        try:
            L, _, _ = solver.factors()
            nnz = int(L.nnz)
        except Exception:  # pragma: no cover - older qdldl without factors()
            nnz = -1
        return solver.solve, "qdldl", nnz
    from scipy.sparse.linalg import splu

    lu = splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    return lu.solve, "superlu", int(lu.L.nnz + lu.U.nnz)
