"""SLS, memory patch (conventions section 4; the default, today's graph): per state i a delta-hat summer
(x_i +, x-hat_i -) and, if any R gain survives, an x-hat summer; per (reading node v, source state j)
one shared delay line tapped only at the lags read (R(k) reads lag k-1 for k >= 2, M(k) reads lag k-1
for k >= 1); a link j -> v with latency lambda(hop) when v is not j's node; a summer and an actuator
per actuator. Its loop closes as x = R psi, u = M psi, psi = (I + Delta(z))^-1 w (section 7)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, Role
from mesocircuit.core.methods import Method, Realization
from mesocircuit.realizations import _build
from mesocircuit.realizations._response import as_rows, run_response
from mesocircuit.realizations.base import Gains, RealizationBase, register
from mesocircuit.realizations.health import psi_loop_health, sls_designed_health

__all__ = ["SLSPatch", "gains_of_parts", "sls_candidate_gains", "sls_response", "SLS_GAIN_ROLES"]

# the read-back of an SLS graph: R gains are matrix 0, M gains matrix 1
SLS_GAIN_ROLES = {Role.R_GAIN: 0, Role.M_GAIN: 1}


def gains_of_parts(parts) -> Gains:
    """Gains from (matrix, k, coo[, support]) parts in the compiler's canonical order: zeros left out, except
    on a part's boolean `support` (the entries the constraints allow), which is kept whole (exact zeros
    included) so that the candidates, and the tolerance's "dropped N of M", are structural, not round-off."""
    matrix, ks, rows, cols, vals = [], [], [], [], []
    for which, k, coo, *support in parts:
        if support and support[0] is not None:
            coo = _on_support(coo, support[0])
            nz = np.ones(coo.data.size, dtype=bool)   # every support entry, zero or not
        else:
            nz = coo.data != 0
        matrix.append(np.full(nz.sum(), which, np.int8))
        ks.append(np.full(nz.sum(), k, np.int16))
        rows.append(coo.row[nz].astype(np.int64))
        cols.append(coo.col[nz].astype(np.int64))
        vals.append(coo.data[nz])
    g = Gains(*(np.concatenate(x) if x else np.zeros(0) for x in (matrix, ks, rows, cols, vals)))
    order = np.lexsort((g.row, g.col, g.k, g.matrix))
    return g.subset(order)


def _on_support(coo, support) -> sp.coo_array:
    """The matrix on the union of its support mask and its stored nonzeros (maps hold only support entries,
    so this is the support), with explicit zeros where the support allows an entry the solver left at 0."""
    mat = sp.csr_array(coo)
    pattern = sp.csr_array(sp.csr_array(support, dtype=np.float64) + abs(mat))
    pattern.sum_duplicates()
    rows = np.repeat(np.arange(pattern.shape[0]), np.diff(pattern.indptr))
    cols = pattern.indices.astype(np.int64)
    vals = np.asarray(mat[rows, cols], dtype=np.float64).ravel() if rows.size else np.zeros(0)
    return sp.coo_array((vals, (rows, cols)), shape=pattern.shape)


def sls_candidate_gains(maps, with_r: bool = True) -> Gains:
    """R(k), k >= 2 (R(1) cancels in the realization (z R - I) and R(0) = 0) and M(k), k >= 1, each on its
    support (exact zeros included: the compile tolerance drops them, counted)."""
    T = maps.horizon
    parts = [(0, k, sp.coo_array(maps.R[k]), maps.support_R(k)) for k in range(2, T + 1)] if with_r else []
    parts += [(1, k, sp.coo_array(maps.M[k]), maps.support_M(k)) for k in range(1, T + 1)]
    return gains_of_parts(parts)


def sls_response(A, B, R, M, steps: int, transposed: bool = False, chunk: int = 4096):
    """The realization equations of conventions section 4 on sparse maps: delta-hat = x - x-hat,
    x-hat(t) = sum_k R(k) delta-hat(t+1-k), u(t) = sum_k M(k) delta-hat(t+1-k)."""
    Rt, Mt = [as_rows(r, transposed) for r in R], [as_rows(x, transposed) for x in M]
    T = len(R) - 1
    n = B.shape[0]
    # x-hat(t) = sum_k delta-hat(t+1-k) R(k)^T: the histories side by side times the stacked R(k)^T
    R_cat = sp.csr_array(sp.vstack(Rt[2:], format="csr")) if T >= 2 else None
    M_cat = sp.csr_array(sp.vstack(Mt[1:], format="csr"))

    def controller(j0, j1):
        empty_n = sp.csr_array((j1 - j0, n))
        history = []

        def step(t, x, pruned):
            past = [history[t + 1 - k] if t + 1 - k >= 0 else empty_n for k in range(2, T + 1)]
            xhat = sp.hstack(past, format="csr") @ R_cat if past else empty_n
            history.append(pruned(x - xhat))
            # M(k) reads delta-hat(t+1-k), k = 1..T: the newest history, then those R(k) read
            return sp.hstack([history[t]] + past, format="csr") @ M_cat
        return step

    return run_response(A, B, Rt + Mt, controller, steps, chunk)


def sls_statespace(gains: Gains, n: int, m: int, T: int):
    """The SLS controller from x to u: its state is the delta-hat history xi = (delta-hat(t-1), ...,
    delta-hat(t-T+1)); delta-hat(t) = x(t) - sum_{k>=2} R(k) delta-hat(t+1-k), u(t) = sum_{k>=1} M(k)
    delta-hat(t+1-k), so D = M(1), C = [M(k) - M(1) R(k)]_{k=2..T}, A shifts xi with first block row
    -[R(2) .. R(T)]. The sensing delay only zeroes early M(k): the map x -> u is the same."""
    R = [r.toarray() for r in gains.elements(0, T + 1, n, n)]
    M = [x.toarray() for x in gains.elements(1, T + 1, m, n)]
    M1 = M[1] if T >= 1 else np.zeros((m, n))
    if T <= 1:
        return np.zeros((0, 0)), np.zeros((0, n)), np.zeros((m, 0)), M1.copy()
    states = n * (T - 1)
    A = np.zeros((states, states))
    A[:n, :] = -np.hstack(R[2:])
    if T > 2:
        A[n:, :-n] = np.eye(n * (T - 2))
    B = np.zeros((states, n))
    B[:n] = np.eye(n)
    C = np.hstack([M[k] - M1 @ R[k] for k in range(2, T + 1)])
    return A, B, C, M1.copy()


class SLSPatch(RealizationBase):
    name = Realization.PATCH
    method = Method.SLS
    psi_form = True
    gain_roles = SLS_GAIN_ROLES

    def candidate_gains(self, maps) -> Gains:
        return sls_candidate_gains(maps)

    def lower(self, b: GraphBuilder, maps, gains: Gains, plant_block: bool) -> None:
        lower_patch(b, maps, gains, plant_block)

    def response(self, A, B, gains: Gains, horizon: int, steps: int, chunk: int = 4096):
        n, m = B.shape
        T = horizon
        return sls_response(A, B, gains.elements(0, T + 1, n, n, True), gains.elements(1, T + 1, m, n, True),
                            steps, True, chunk)

    def response_of(self, A, B, R, M, K, steps: int, transposed: bool = False, chunk: int = 4096):
        return sls_response(A, B, R, M, steps, transposed, chunk)


    def statespace_size(self, n: int, m: int, T: int) -> int:
        return n * max(T - 1, 0)

    def statespace(self, gains: Gains, n: int, m: int, T: int, plant):
        return sls_statespace(gains, n, m, T)

    def health(self, graph):
        return psi_loop_health(graph, self.read_gains(graph))

    def designed_health(self, maps):
        return sls_designed_health(maps)


@dataclass
class SLSFrame:
    """What every state-feedback SLS realization shares: per state a delta-hat summer (x +, x-hat -),
    an x-hat summer per state with R gains, the actuators and their summers; and per gain its
    reading node and the lag of delta-hat it reads (R(k): k - 1; M(k): k - 1 - s)."""

    delta: np.ndarray
    xhat_of: np.ndarray
    u_of: np.ndarray
    has_xhat: np.ndarray
    reader: np.ndarray
    lag: np.ndarray
    is_r: np.ndarray


def sls_frame(b: GraphBuilder, maps, gains: Gains, plant_block: bool) -> SLSFrame:
    plant = maps.plant
    n = plant.n_states
    pid, sensors = _build.add_plant_and_sensors(b, maps, BlockKind.SENSOR, plant_block)
    delta = b.add_blocks(np.full(n, BlockKind.SUMMER), plant.state_node, role=Role.DELTA,
                         index=np.arange(n), source=np.arange(n))
    # x_j -> delta-hat_j is on a forward path when some M gain reads delta-hat_j; when only R gains do,
    # x_j reaches the actuators only through other nodes' x-hat: it is then part of the predictive IFP
    read_by_m = np.zeros(n, dtype=bool)
    read_by_m[gains.col[gains.matrix == 1]] = True
    read_by_r = np.zeros(n, dtype=bool)
    read_by_r[gains.col[gains.matrix == 0]] = True
    sensed = np.where(read_by_r & ~read_by_m, EdgeClass.PREDICTIVE_IFP, EdgeClass.FORWARD).astype(np.int8)
    b.connect_many(_build.sensed(b, maps, sensors, sensed), delta, sign=1, intent=sensed)
    r_rows = unique(gains.row[gains.matrix == 0])
    xhat = b.add_blocks(np.full(r_rows.size, BlockKind.SUMMER), plant.state_node[r_rows], role=Role.XHAT,
                        index=r_rows)
    b.connect_many(xhat, delta[r_rows], sign=-1, intent=EdgeClass.PREDICTIVE_IFP)
    xhat_of = np.full(n, -1, dtype=np.int64)
    xhat_of[r_rows] = xhat
    u_of = _build.add_actuators(b, maps, gains, pid, plant_block)
    is_r = gains.matrix == 0
    reader = _build.gain_nodes(maps, gains)
    # delta-hat and x-hat run s steps behind real time: R(k) reads lag k - 1 of delta-hat, M(k) reads
    # delta-hat(t + 1 - k) = lag k - 1 - s (the sensing-delay support keeps it >= the link latency)
    lag = gains.k.astype(np.int64) - 1 - np.where(is_r, 0, maps.problem.sense_delay)
    has_xhat = np.zeros(n, dtype=bool)
    has_xhat[r_rows] = True
    return SLSFrame(delta=delta, xhat_of=xhat_of, u_of=u_of, has_xhat=has_xhat, reader=reader, lag=lag, is_r=is_r)


def patch_reads(b: GraphBuilder, maps, gains: Gains, frame: SLSFrame) -> None:
    """One shared delay line per (reading node, source state), tapped at the lags read, fed by one link
    of latency lambda when the source lives elsewhere; then the gains on its taps."""
    n = maps.plant.n_states
    reader, lag, is_r, delta = frame.reader, frame.lag, frame.is_r, frame.delta
    # the largest lag an M gain reads on each line decides whether a cell is on a forward path
    lines_probe = unique(reader.astype(np.int64) * n + gains.col)
    fwd_lag = np.full(lines_probe.size, -1, dtype=np.int64)
    pair_idx = np.searchsorted(lines_probe, reader.astype(np.int64) * n + gains.col)
    np.maximum.at(fwd_lag, pair_idx[~is_r], lag[~is_r])
    lines, pair_of_read = _build.add_lines(b, maps, reader, gains.col, lag, delta, ifp_source=frame.has_xhat,
                                           forward_lag=fwd_lag)
    for mask, role, dest, tap_intent in ((is_r, Role.R_GAIN, frame.xhat_of, EdgeClass.PREDICTIVE_IFP),
                                         (~is_r, Role.M_GAIN, frame.u_of, EdgeClass.FORWARD)):
        _build.add_gain_blocks(b, maps, gains.subset(mask), lines, pair_of_read[mask], lag[mask], delta, role, dest,
                               tap_intent=tap_intent, out_intent=tap_intent)


def lower_patch(b: GraphBuilder, maps, gains: Gains, plant_block: bool) -> None:
    patch_reads(b, maps, gains, sls_frame(b, maps, gains, plant_block))


register(SLSPatch())
