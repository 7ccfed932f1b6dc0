"""ClosedLoopMaps: the frozen result of synthesis (spectral elements, supports, costs, health)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.display import maps_html, maps_repr
from mesocircuit.synthesis.hops import receiver_hops
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem, comm_latency

__all__ = ["ClosedLoopMaps", "feasibility_residuals", "h2_cost", "maps_from_triplets"]


@dataclass(frozen=True, eq=False)
class ClosedLoopMaps:
    """The closed-loop maps a synthesis returns: spectral elements R(k) and M(k), k = 0..T.

    R(k) is n_states x n_states and M(k) n_inputs x n_states, each a CSR array holding only
    support entries: for an impulse w(0) = e_j the closed loop gives x(k) = R(k) e_j and
    u(k) = M(k) e_j. For LQR, `K` is the static gain (u = K x) and R, M its closed-loop impulse
    response truncated at T. Frozen; made by `synthesize`, not by hand.

    Attributes
    ----------
    plant : Plant
        The plant the maps were synthesized for.
    problem : SynthesisProblem
        The problem they solve.
    R, M : tuple of scipy.sparse.csr_array
        R[k] and M[k] for k = 0..T.
    state_hops, actuator_hops : scipy.sparse.csr_array
        Hop + 1 for every (state, state) and (actuator, state) pair within the largest support
        radius; the support of R(k) / M(k) is the subset with hop <= ``radius[k]`` (M(0) only
        when M-Design is causal).
    radius : numpy.ndarray
        The support radius in hops for each k (inf: unbounded).
    h2_cost : float
        The H2 cost sum_k ||Q^1/2 R(k)||_F^2 + ||R_u^1/2 M(k)||_F^2.
    lqr_cost : float or None
        The infinite-horizon LQR cost J_LQR with the same weights (None when not computed).
    normalized_cost : float or None
        h2_cost / lqr_cost (None without a reference, or for objectives other than H2).
    feasibility_residual : numpy.ndarray
        The largest absolute violation of R(k+1) = A R(k) + B M(k) (+ I at k = 0), for each
        k = 0..T-1.
    residual : scipy.sparse.csr_array or None
        Delta = A R(T) + B M(T) of a truncated horizon (None for FIR problems).
    K : numpy.ndarray or None
        The LQR gain, shape (n_inputs, n_states); None for other methods.
    solver, backend, status : str
        The solver used ("columnwise", "cvxpy-clarabel" or "dare"), where the columns ran
        ("serial", "joblib[k]", "dask") and the solver status.
    solve_time : float
        Seconds the solve took.
    notes : tuple of str
        What the synthesis wants a reader to know.
    lqr_method : str or None
        How the LQR reference was computed ("dense", "fourier", "dare"; None: not computed).
    lqr_note : str
        What the reference is, or why it was skipped.
    approx, rfd, refine : object or None
        Records of approximate localization, actuator selection and refinement, when they made
        these maps.
    extensions : tuple of str
        The user hooks the synthesis ran with ("constraints", "objective").
    method : str
        The problem's method.
    horizon, n_states, n_inputs : int
        T, n and m.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> maps = mc.synthesize(mc.ring(), mc.SynthesisProblem(locality=2, comm_speed=1))
    >>> maps.horizon, maps.n_states, maps.n_inputs
    (20, 8, 4)
    >>> maps.dense_R().shape          # (T + 1, n, n), index k first
    (21, 8, 8)
    >>> import numpy as np
    >>> maps.R[0].nnz, bool(np.allclose(maps.R[1].toarray(), np.eye(8)))   # SLS: R(0) = 0, R(1) = I
    (0, True)
    """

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

    def __repr__(self) -> str:  # one line, for notebooks and logs (synthesis/display.py)
        return maps_repr(self)

    def _repr_html_(self) -> str:
        return maps_html(self)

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
        """Steps a signal needs to travel `hops` hops under this problem's delays (conventions section 4)."""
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


def h2_cost(R, M, Q, Ru) -> float:
    """sum_k ||Q^1/2 R(k)||_F^2 + ||Ru^1/2 M(k)||_F^2, all k at once (elements side by side)."""
    total = 0.0
    for elements, weight in ((R, Q), (M, Ru)):
        stacked = sp.hstack(elements, format="csr")
        if stacked.nnz:
            total += float(stacked.multiply(weight @ stacked).sum())
    return total



def maps_from_triplets(triplets, plant: Plant, T: int):
    """(R, M): the per-k CSR elements R(0..T), M(0..T) from (kind, k, row, col, value) triplets (kind 0: R,
    1: M): one sort, then each element's index arrays are slices (no per-element COO conversion)."""
    kind, k, row, col, val = triplets
    n, m = plant.n_states, plant.n_inputs
    # one int64 key (element, row, col): a stable sort of it (timsort, on the runs the column solves
    # leave) is many times faster than a lexsort over the four arrays
    element = kind.astype(np.int64) * (T + 1) + k
    key = (element * max(n, m) + row) * n + col
    order = np.argsort(key, kind="stable")
    element, row, col, val = element[order], row[order], col[order], val[order]
    del key, order
    bounds = np.searchsorted(element, np.arange(2 * (T + 1) + 1))
    R, M = [], []
    for which, rows, out in ((0, n, R), (1, m, M)):
        for kk in range(T + 1):
            s, e = bounds[which * (T + 1) + kk], bounds[which * (T + 1) + kk + 1]
            indptr = np.searchsorted(row[s:e], np.arange(rows + 1)).astype(np.int32)
            out.append(sp.csr_array((val[s:e], col[s:e].astype(np.int32), indptr), shape=(rows, n)))
    return R, M

