"""The centralized optimal output-feedback cost that normalizes the output-feedback H2 cost: the
controller with the same information as SLS's (u(t) may read y(0..t-s), s the sensing delay), i.e. a Kalman filter in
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

Sensing delay s (conventions sections 3 and 9: every measurement reaches its node's controller s steps late,
so the SLS controller's u(t) reads y(0..t-s) and no earlier lag: L(k) = 0 for k < s, M(k) = 0 for k <= s).
The reference gets the same information: u(t) = K E[x(t) | y(0..t-s), u(0..t-1)] (the information pattern
is still classical, so the derivation above holds with this conditional mean; the inputs are the
controller's own). Then x(t) - E[...] = A^s (x(t-s) - E[x(t-s) | y(0..t-s)]) + sum_{j<s} A^j w(t-1-j), the
w's independent of the filtered error, so Sigma_s = A^s Sigma A^s' + sum_{j<s} A^j W A^j' (Sigma run s
steps through the open-loop prediction Sigma <- A Sigma A' + W) and J* = sigma_w^2 tr(X) + tr(K' G K Sigma_s).
Without this the reference would read y(t) that the controller cannot, and the normalized cost of a
sense-delayed design would compare it with a better-informed controller.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from mesocircuit.core.errors import InfeasibleError, InputError

__all__ = ["centralized_h2", "fourier_centralized_h2", "kalman_filtered_covariance", "REFERENCE_LIMIT",
           "AUTO_DENSE_LIMIT", "predicted_covariance", "information_text"]

# dense Riccati equations (O(n^3)) above this many states are refused
REFERENCE_LIMIT = 2000
# without a Fourier decomposition, the reference is computed by default (reference=None) up to this many
# states (the dense Riccati solves take minutes at 10^3 on a shared 2-core machine)
AUTO_DENSE_LIMIT = 500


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


def predicted_covariance(A: np.ndarray, Sigma: np.ndarray, W: np.ndarray, steps: int) -> np.ndarray:
    """Sigma_s = A^s Sigma A^s' + sum_{j<s} A^j W A^j' (s = `steps`): the error covariance of predicting
    x(t) from the estimate of x(t - s) and the known inputs. Batched over leading axes; A may be complex
    (the Fourier blocks), A' is then the conjugate transpose."""
    AH = np.swapaxes(A.conj(), -1, -2)
    for _ in range(int(steps)):
        Sigma = A @ Sigma @ AH + W
    return (Sigma + np.swapaxes(Sigma.conj(), -1, -2)) / 2


def information_text(sense_delay: int) -> str:
    """What the reference's controller reads (the same as the SLS controller's)."""
    return "same information as u(t) = K(y(0..t))" if not sense_delay else \
        f"same information as u(t) = K(y(0..t-{int(sense_delay)})), sensing delay s = {int(sense_delay)}"


def centralized_h2(plant, meas, Q, Ru, sense_delay: int = 0) -> float:
    """J* = sigma_w^2 tr(X) + tr(K' G K Sigma_s): the optimal H2 cost of any causal controller that reads
    y(0..t-s) at time t (s = `sense_delay`, the SLS controller's information), for the plant, the
    measurement and the weights Q, Ru (sparse or dense)."""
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
    Sigma = predicted_covariance(A, kalman_filtered_covariance(A, C, W, V), W, sense_delay)
    return float(meas.sigma_w ** 2 * np.trace(X) + np.trace(K.T @ G @ K @ Sigma))


def fourier_centralized_h2(plant, meas, Q, Ru, sense_delay: int = 0) -> tuple[float, str] | None:
    """The same J* through the discrete Fourier decomposition when the plant, the weights and the
    measurement are invariant under a node lattice's translations (checked entry by entry, not
    assumed; synthesis.symmetry): X, K, G and Sigma are then block-diagonal in the Fourier basis and
    J* = sum over frequencies of sigma_w^2 tr(X_l) + tr(K_l^H G_l K_l Sigma_l), each block from a small
    complex Riccati equation (LQR, and the filter's on (A_l^H, C_l^H)). O(n) for a fixed cell size.
    Returns (J*, note), or None when no lattice applies (or sigma_v = 0 with a block not fully sensed)."""
    from functools import partial

    import scipy.sparse as sp

    from mesocircuit.synthesis.lqr_fourier import batched_dare, cell_indices, conj_transpose, fourier_symbol
    from mesocircuit.linalg.symmetry import NodeLayout, is_invariant, node_symmetry
    from mesocircuit.core.threads import one_blas_thread

    lattice = node_symmetry(plant, Q, Ru)
    if lattice is None:
        return None
    N = plant.n_nodes
    states, sensors = NodeLayout(plant.state_node, N), NodeLayout(meas.sensor_node, N)
    nodes = np.arange(N)
    for axis in lattice.generators():
        image = partial(lattice.move, axis=axis)
        if np.any(sensors.counts[image(nodes)] != sensors.counts):
            return None
        if not is_invariant(sp.csr_array(meas.C), sensors.moved(image), states.moved(image)):
            return None
    xs, us, ys = cell_indices(plant.state_node, lattice), cell_indices(plant.actuator_node, lattice), \
        cell_indices(meas.sensor_node, lattice)
    p = lattice.periods
    A, B, C = fourier_symbol(plant.A, xs, xs, p), fourier_symbol(plant.B, xs, us, p), fourier_symbol(meas.C, ys, xs, p)
    Ql, Rl = fourier_symbol(Q, xs, xs, p), fourier_symbol(Ru, us, us, p)
    L, n, q = A.shape[0], A.shape[1], C.shape[1]
    W = np.broadcast_to(meas.sigma_w ** 2 * np.eye(n), (L, n, n)).astype(complex)
    V = np.broadcast_to(meas.sigma_v ** 2 * np.eye(q), (L, q, q)).astype(complex)
    with one_blas_thread():
        X = batched_dare(A, B, Ql, Rl)
        G = Rl + conj_transpose(B) @ X @ B
        K = -np.linalg.solve(G, conj_transpose(B) @ X @ A)
        if meas.sigma_v > 0:
            try:
                P = batched_dare(conj_transpose(A), conj_transpose(C), W, V)
            except InfeasibleError as exc:  # the dual problem's "unreachable" is the filter's "unseen"
                raise InfeasibleError(f"the Kalman filter's Riccati equation has no stabilizing solution "
                                      f"({str(exc).splitlines()[0]})", cause="the plant is not detectable from "
                                      "these sensors (an unstable mode they cannot see)",
                                      remedy="sense more nodes") from None
            S = C @ P @ conj_transpose(C) + V
            Sigma = P - P @ conj_transpose(C) @ np.linalg.solve(S, C @ P)
        elif q >= n and np.all(np.linalg.matrix_rank(C) == n):
            Sigma = np.zeros_like(A)
        else:
            return None
        Sigma = predicted_covariance(A, Sigma, W, sense_delay)
        cost = meas.sigma_w ** 2 * np.trace(X, axis1=1, axis2=2).real.sum() + \
            np.trace(conj_transpose(K) @ G @ K @ Sigma, axis1=1, axis2=2).real.sum()
    delayed = f", {information_text(sense_delay)}" if sense_delay else ""
    note = (f"centralized optimal (Kalman current estimator + LQR){delayed}, exact through the discrete Fourier "
            f"decomposition: plant and sensors are invariant under the {lattice.describe()} ({L} pairs of "
            f"Riccati equations of {n} state{'s' if n != 1 else ''})")
    return float(cost), note
