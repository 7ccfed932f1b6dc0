"""Infinite-horizon LQR from the discrete algebraic Riccati equation (the normalizing reference)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from mesocircuit.errors import InfeasibleError, SolverError

__all__ = ["lqr_gain", "lqr_cost", "LQR_REFERENCE_LIMIT"]

# above this many states the dense DARE (O(n^3)) is skipped unless asked for explicitly
LQR_REFERENCE_LIMIT = 1500


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, Ru: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K (u = K x) and the Riccati solution X; J_LQR = trace(X) for unit impulses at every state."""
    try:
        X = sla.solve_discrete_are(A, B, Q, Ru)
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


def lqr_cost(A, B, Q, Ru) -> float:
    """J_LQR = trace(X), X = A_cl' X A_cl + Q + K' Ru K (equal to the DARE solution)."""
    _, X = lqr_gain(A, B, Q, Ru)
    return float(np.trace(X))
