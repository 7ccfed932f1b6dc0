"""ClosedLoopMaps: the frozen result of synthesis (spectral elements, supports, costs, health)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from mesocircuit.errors import InputError
from mesocircuit.methods import Method
from mesocircuit.synthesis.plant import Plant, hop_table, receiver_hops
from mesocircuit.synthesis.problem import SynthesisProblem, comm_latency

__all__ = ["ClosedLoopMaps", "feasibility_residuals"]


@dataclass(frozen=True, eq=False)
class ClosedLoopMaps:
    """Spectral elements R(k) (n_states x n_states) and M(k) (n_inputs x n_states), k = 0..T,
    each a CSR array holding only support entries. For LQR, `K` is the static gain (u = K x) and
    R, M its closed-loop impulse response truncated at T.

    `state_hops` / `actuator_hops` store hop + 1 for every pair within the largest support radius;
    the support of R(k) / M(k) is the subset with hop <= `radius[k]` (M(0) only if `m0_free`)."""

    plant: Plant
    problem: SynthesisProblem
    R: tuple
    M: tuple
    state_hops: sp.csr_array
    actuator_hops: sp.csr_array
    radius: np.ndarray
    h2_cost: float
    lqr_cost: float | None
    feasibility_residual: np.ndarray
    residual: sp.csr_array | None
    K: np.ndarray | None = None
    solver: str = ""          # "columnwise", "cvxpy-clarabel" or "dare"
    backend: str = "serial"   # where the columns ran: "serial", "joblib[k]" or "dask"
    status: str = "optimal"
    solve_time: float = 0.0
    notes: tuple = field(default=())
    lqr_method: str | None = None  # how lqr_cost was computed: "dense", "fourier", "dare" (LQR) or None
    lqr_note: str = ""             # what the reference is, or why it was skipped
    approx: object = None          # approx_local.ApproxLocality when approximate localization made these maps
    rfd: object = None             # synthesis.rfd.RfdRecord when the actuators were chosen by rfd
    refine: object = None          # synthesis.refine.RefineRecord when these are a refined controller's maps
    extensions: tuple = ()         # the user hooks the synthesis ran with: "constraints", "objective"

    def __repr__(self) -> str:  # one line, for notebooks and logs (mesocircuit.notebook)
        from mesocircuit.notebook import maps_repr

        return maps_repr(self)

    @property
    def method(self) -> str:
        return self.problem.method

    @property
    def horizon(self) -> int:
        return len(self.R) - 1

    @property
    def n_states(self) -> int:
        return self.plant.n_states

    @property
    def n_inputs(self) -> int:
        return self.plant.n_inputs

    @property
    def normalized_cost(self) -> float | None:
        # J_LQR = 0 (e.g. Q = 0 on a stable plant: doing nothing is optimal) leaves no scale to
        # normalize by; round-off can even make it a tiny negative number
        if self.lqr_cost is None or self.lqr_cost <= 1e-12 * max(1.0, abs(self.h2_cost)):
            return None
        if self.problem.objective != "h2" or self.problem.l1_weight or "objective" in self.extensions:
            return None   # J / J_LQR compares H2 optima; an H-inf or L1 design did not minimize H2
        return self.h2_cost / self.lqr_cost

    @property
    def off_recursion(self) -> bool:
        """True when R, M are a controller's maps rather than the closed loop that controller closes
        (approximate localization, a refined controller): the compiled graph must then reproduce the
        controller's own response, and its health reads every D_k, not only D_T."""
        return self.approx is not None or self.refine is not None

    @property
    def m0_free(self) -> bool:
        return self.method == Method.MDESIGN and self.problem.causal

    @property
    def residual_norm(self) -> float:
        """Frobenius norm of Delta = A R(T) + B M(T); 0 for FIR problems."""
        return 0.0 if self.residual is None else float(sp.linalg.norm(self.residual))

    def support_R(self, k: int) -> sp.csr_array:
        """Boolean CSR mask of the entries R(k) may use."""
        if k == 0:
            return sp.csr_array(self.state_hops.shape, dtype=bool)
        return _mask_within(self.state_hops, self.radius[k])

    def support_M(self, k: int) -> sp.csr_array:
        if k == 0 and not self.m0_free:
            return sp.csr_array(self.actuator_hops.shape, dtype=bool)
        mask = _mask_within(self.actuator_hops, self.radius[k])
        if self.problem.sense_delay and mask.nnz:  # the sensing delay zeroes early M(k) entries
            mask = sp.csr_array(mask)
            hops = self.actuator_hops[mask.nonzero()]
            keep = self.problem.sensing_allows(k, np.asarray(hops).ravel() - 1)
            mask.data = keep
            mask.eliminate_zeros()
        return mask

    def dense_R(self) -> np.ndarray:
        """R as a dense (T+1, n_states, n_states) array, index k first."""
        _guard_dense(self.horizon, self.n_states, self.n_states)
        return np.stack([r.toarray() for r in self.R])

    def dense_M(self) -> np.ndarray:
        _guard_dense(self.horizon, self.n_inputs, self.n_states)
        return np.stack([m.toarray() for m in self.M])

    def comm_latency(self, hops) -> np.ndarray:
        """Steps a signal needs to travel `hops` hops under this problem's delays (DESIGN.md section 4)."""
        if self.method == Method.LQR:
            return np.zeros_like(np.asarray(hops, dtype=np.int64))
        return comm_latency(hops, self.problem.comm_speed, self.problem.act_delay)

    def pair_hops(self, rows_nodes: np.ndarray, cols_nodes: np.ndarray) -> np.ndarray:
        """Hop distance between node pairs within the largest support radius (one vectorized lookup;
        the node hop table is built for each call, so ask for all pairs at once)."""
        node_table = self.node_hop_table()
        vals = np.asarray(node_table[rows_nodes, cols_nodes]).ravel().astype(np.int64)
        if np.any(vals == 0):
            raise InputError("a node pair outside the stored hop table was requested; it lies beyond the "
                             "support radius, so no gain can connect it")
        return vals - 1

    def node_hop_table(self) -> sp.csr_array:
        """hop + 1 between network nodes, [receiver, source], for every pair within the largest support radius
        (locality_graph "directed": along the plant's couplings source -> receiver)."""
        finite = self.radius[np.isfinite(self.radius)]
        rmax = None if np.any(~np.isfinite(self.radius)) else int(finite.max(initial=0))
        return receiver_hops(self.plant, bool(getattr(self.problem, "directed", False)), rmax)


def _mask_within(hops: sp.csr_array, radius: float) -> sp.csr_array:
    mask = hops.copy().astype(np.int32)
    mask.data = (mask.data - 1 <= radius).astype(np.int32)
    mask.eliminate_zeros()
    return mask.astype(bool)


def _guard_dense(T, rows, cols):
    size = (T + 1) * rows * cols * 8
    if size > 4 * 2**30:
        raise InputError(f"a dense ({T + 1}, {rows}, {cols}) array needs {size / 2**30:.1f} GiB; "
                         f"use the sparse R[k], M[k] elements instead")


def feasibility_residuals(plant: Plant, R, M, fir: bool) -> tuple[np.ndarray, sp.csr_array]:
    """Max-abs violation of R(k+1) = A R(k) + B M(k) (+ I at k = 0) for k = 0..T-1, and Delta.

    All k at once: the elements are laid side by side ([R(0) .. R(T-1)] etc.), so the check is three
    sparse products whatever T is."""
    T = len(R) - 1
    n = plant.n_states
    A, B = plant.A, plant.B
    prev_R = sp.hstack(R[:T], format="csr")
    prev_M = sp.hstack(M[:T], format="csr")
    nxt = sp.hstack(R[1:], format="csr")
    first = sp.hstack([sp.identity(n, format="csr")] + [sp.csr_array((n, n))] * (T - 1), format="csr")
    diff = sp.csr_array(nxt - A @ prev_R - B @ prev_M - first).tocoo()
    out = np.zeros(T + (1 if fir else 0))
    np.maximum.at(out, diff.col // n, np.abs(diff.data))
    delta = sp.csr_array(A @ R[T] + B @ M[T])
    if fir:
        out[T] = float(np.abs(delta.data).max(initial=0.0))
    return out, delta
