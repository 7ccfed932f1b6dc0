"""Infinite-horizon LQR from the discrete algebraic Riccati equation (the normalizing reference)."""

from __future__ import annotations

import numpy as np

from mesocircuit.core.errors import InfeasibleError, SolverError

__all__ = ["lqr_gain", "LQR_REFERENCE_LIMIT"]

# above this many states the dense DARE (O(n^3)) is skipped unless asked for explicitly
LQR_REFERENCE_LIMIT = 1100
# up to this many states scipy's Schur-based solver is used; above it the doubling algorithm
SCHUR_LIMIT = 200


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, Ru: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K (u = K x) and the Riccati solution X; J_LQR = trace(X) for unit impulses at every state.
    Computed with one BLAS thread so that reports are bit-for-bit reproducible."""
    import scipy.linalg  # noqa: F401 - loaded before the limit, which covers only the libraries loaded by then
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        return _lqr_gain(A, B, Q, Ru)


def _lqr_gain(A, B, Q, Ru):
    import scipy.linalg as sla

    try:
        X = sla.solve_discrete_are(A, B, Q, Ru) if A.shape[0] <= SCHUR_LIMIT else _doubling_dare(A, B, Q, Ru)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InfeasibleError(
            f"the Riccati equation has no stabilizing solution ({exc})",
            cause="the plant is not stabilizable with these actuators (an unstable mode they cannot reach)",
            remedy="actuate more nodes, or lower the spectral radius so that unreachable modes are stable",
        ) from None
    if not np.all(np.isfinite(X)):
        raise SolverError("the Riccati solution is not finite", status="nonfinite")
    K = -np.linalg.solve(Ru + B.T @ X @ B, B.T @ X @ A)
    rho = float(np.max(np.abs(np.linalg.eigvals(A + B @ K))))
    if rho >= 1.0:
        raise InfeasibleError(
            f"the LQR closed loop is not stable (spectral radius {rho:.4f})",
            cause="the plant is not stabilizable with these actuators",
            remedy="actuate more nodes, or lower the spectral radius",
        )
    return K, X


def _doubling_dare(A, B, Q, Ru, tol=1e-13, max_iter=60) -> np.ndarray:
    """Structure-preserving doubling for X = A'XA - A'XB (Ru + B'XB)^-1 B'XA + Q: quadratically
    convergent, a few dense products per step (about 10x faster than the Schur method at n = 1000).
    Raises ValueError when it does not converge (e.g. an unstabilizable plant)."""
    n = A.shape[0]
    eye = np.eye(n)
    Ak, Gk, Hk = A.copy(), B @ np.linalg.solve(Ru, B.T), Q.copy()
    for _ in range(max_iter):
        W = eye + Gk @ Hk
        WA = np.linalg.solve(W, Ak)
        WG = np.linalg.solve(W, Gk)
        H_next = Hk + Ak.T @ Hk @ WA
        G_next = Gk + Ak @ WG @ Ak.T
        Ak = Ak @ WA
        done = np.abs(H_next - Hk).max() <= tol * max(1.0, np.abs(H_next).max())
        Gk, Hk = (G_next + G_next.T) / 2, (H_next + H_next.T) / 2
        if not np.all(np.isfinite(Hk)):
            break
        if done:
            return Hk
    raise ValueError("the doubling iteration did not converge")
