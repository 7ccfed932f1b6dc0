"""The centralized optimal output-feedback cost that normalizes the output-feedback H2 cost: the
controller with the same information as SLS's (u(t) may read y(0..t)), i.e. a Kalman filter in
current-estimator form feeding the LQR gain, from the two Riccati equations.

Derivation (W = sigma_w^2 I, V = sigma_v^2 I, G = Ru + B' X B, K the LQR gain, X its Riccati solution):
completing the square, x'Qx + u'Ru u = x'Xx - (Ax + Bu)' X (Ax + Bu) + (u - Kx)' G (u - Kx) for every x, u.
In stationarity E x(t+1)' X x(t+1) = E (Ax + Bu)' X (Ax + Bu) + tr(X W) (w(t) is independent of x(t), u(t)),
so the cost per step is J = tr(X W) + E (u - Kx)' G (u - Kx). The controller knows y(0..t); the second
term is smallest for u(t) = K E[x(t) | y(0..t)] and then equals tr(K' G K Sigma), Sigma the filtered
(current) error covariance: Sigma = P - P C' (C P C' + V)^-1 C P, P the predicted covariance from the
filter Riccati equation P = A P A' - A P C' (C P C' + V)^-1 C P A' + W. Hence
J* = sigma_w^2 tr(X) + tr(K' G K Sigma); with every state measured exactly (C of full column rank,
V = 0) Sigma = 0 and J* is the LQR cost.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from mesocircuit.errors import InfeasibleError, InputError

__all__ = ["centralized_h2", "kalman_filtered_covariance", "REFERENCE_LIMIT"]

# dense Riccati equations (O(n^3)) above this many states are refused
REFERENCE_LIMIT = 2000


def kalman_filtered_covariance(A: np.ndarray, C: np.ndarray, W: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Sigma = Cov(x(t) - E[x(t) | y(0..t)]) in steady state (the current-estimator error covariance)."""
    n = A.shape[0]
    if C.shape[0] >= n and not np.any(V) and np.linalg.matrix_rank(C) == n:
        return np.zeros((n, n))  # every state is measured exactly
    try:
        P = sla.solve_discrete_are(A.T, C.T, W, V)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InfeasibleError(f"the Kalman filter's Riccati equation has no stabilizing solution ({exc})",
                              cause="the plant is not detectable from these sensors (an unstable mode they cannot see)",
                              remedy="sense more nodes") from None
    P = (P + P.T) / 2
    S = C @ P @ C.T + V
    gain = np.linalg.lstsq(S, C @ P, rcond=1e-13)[0]   # S may be singular when V = 0
    Sigma = P - P @ C.T @ gain
    return (Sigma + Sigma.T) / 2


def centralized_h2(plant, meas, Q, Ru) -> float:
    """J* = sigma_w^2 tr(X) + tr(K' G K Sigma): the optimal H2 cost of any causal controller that reads
    y(0..t) at time t, for the plant, the measurement and the weights Q, Ru (sparse or dense)."""
    from mesocircuit.synthesis.lqr import lqr_gain

    n = plant.n_states
    if n > REFERENCE_LIMIT:
        raise InputError(f"the centralized reference needs dense Riccati solves; {n} states is too many "
                         f"(limit {REFERENCE_LIMIT}); pass reference=False")
    A, B, C = plant.dense_A(), plant.dense_B(), meas.C.toarray()
    Qd = Q.toarray() if hasattr(Q, "toarray") else np.asarray(Q, dtype=float)
    Rd = Ru.toarray() if hasattr(Ru, "toarray") else np.asarray(Ru, dtype=float)
    K, X = lqr_gain(A, B, Qd, Rd)
    G = Rd + B.T @ X @ B
    W = meas.sigma_w ** 2 * np.eye(n)
    V = meas.sigma_v ** 2 * np.eye(C.shape[0])
    Sigma = kalman_filtered_covariance(A, C, W, V)
    return float(meas.sigma_w ** 2 * np.trace(X) + np.trace(K.T @ G @ K @ Sigma))
