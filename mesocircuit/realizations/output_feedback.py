"""SLS output feedback (conventions section 9): the controller z beta = R~+ beta + N~ y, u = M~ beta + L y lowered
per node, i.e. in the time domain

    beta(t) = - sum_{k=2..T} R(k) beta(t+1-k) - sum_{k=1..T} N(k) y(t-k)
    u(t)    =   sum_{k=1..T} M(k) beta(t+1-k) + sum_{k=0..T} L(k) y(t-k)

This module owns its lowering (`compile_output_feedback`), its maps-level response to impulses in w and in v
(`outfb_response`), the read-back of R, N, M, L (and C) from a graph, and the health of the loop the graph
implements (`outfb_health`: the polynomial form of the executed loop over s = [x; beta], from the kept gains).

Per state i at node(i): a beta summer (role BETA). Per sensor q at sensor_node[q]: a measurement summer y_q
(role Y) fed by C gains on the x sensors (plant side, intent PLANT); the measurement noise v_q is injected at
its output (the realization check does so; the plain executors run with v = 0). With a sensing delay s
(conventions section 3) y_q reaches its node's controller through a latency-s element (realizations/_build.sensed,
role SENSE, as state feedback's sensors do; its s steps count as memory): beta runs s steps behind real time,
R(k) and N(k) read their lags k - 1 and k as before, M(k) reads beta at lag k - 1 - s and L(k) the sensed y at
lag k - s (the supports keep both >= the link latency); gains and cells on y record their lag from y_q itself
(s more).
Per (reading node, beta_j) and per (reading node, y_q) one delay line tapped at the lags read, fed by a link of latency lambda(hop)
when the source sits at another node (section 4). Gains: R(k) on beta_j at lag k-1 and N(k) on y_q at lag k
into beta_i (edge sign -1, so the blocks hold R and N themselves), M(k) on beta_j at lag k-1 and L(k) on
y_q at lag k into u_p. Read-back matrices: 0 = R, 1 = M, 2 = N, 3 = L.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import GraphError, InputError
from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, Role
from mesocircuit.core.methods import Method, Realization
from mesocircuit.realizations import _build
from mesocircuit.realizations.base import Gains, RealizationBase, register, register_hook
from mesocircuit.realizations.output_feedback_loop import L_, M_, N_, R_, loop_health
from mesocircuit.realizations.patch import gains_of_parts

__all__ = ["OutputFeedbackRealization", "OUTFB_GAIN_ROLES", "outfb_candidate_gains", "outfb_response",
           "compile_output_feedback", "measurement_of_graph", "outfb_health",
           "outfb_statespace", "OUTFB_MAPS_KEYS", "output_feedback_maps_npz"]

OUTFB_GAIN_ROLES = {Role.R_GAIN: R_, Role.M_GAIN: M_, Role.N_GAIN: N_, Role.L_GAIN: L_}
DEFAULT_TOL = 1e-10


def outfb_candidate_gains(maps) -> Gains:
    """R(2..T) (R(1) = I cancels, R(0) = 0), M(1..T), N(1..T), L(0..T): section 9's realization gains."""
    T = maps.horizon
    sup = maps.supports   # each on its support (exact zeros included), so the candidate count is structural
    parts = [(R_, k, sp.coo_array(maps.R[k]), sup.mask("R", k)) for k in range(2, T + 1)]
    parts += [(M_, k, sp.coo_array(maps.M[k]), sup.mask("M", k)) for k in range(1, T + 1)]
    parts += [(N_, k, sp.coo_array(maps.N[k]), sup.mask("N", k)) for k in range(1, T + 1)]
    parts += [(L_, k, sp.coo_array(maps.L[k]), sup.mask("L", k)) for k in range(0, T + 1)]
    return gains_of_parts(parts)


# ------------------------------------------------------------------ the maps-level response

def outfb_response(A, B, C, gains: Gains, horizon: int, steps: int, source: str = "w", chunk: int = 4096):
    """Generator of (j0, j1, X, U): the loop of plant (A, B, C) and the realization equations with `gains`,
    on unit impulses w(0) = e_j (source "w", j over states) or v(0) = e_q (source "v", q over sensors),
    in blocks; X[k], U[k] (k = 0..steps) are CSR with one row per impulse (row = x(k)^T, u(k)^T)."""
    n, m = B.shape
    p = C.shape[0]
    T = horizon
    At, Bt, Ct = (sp.csr_array(sp.csr_array(X).T) for X in (A, B, C))
    R = gains.elements(R_, T + 1, n, n, True)
    M = gains.elements(M_, T + 1, m, n, True)
    N = gains.elements(N_, T + 1, n, p, True)
    L = gains.elements(L_, T + 1, m, p, True)
    width = n if source == "w" else p
    for j0 in range(0, width, chunk):
        j1 = min(width, j0 + chunk)
        c = j1 - j0
        impulse = sp.csr_array((np.ones(c), (np.arange(c), np.arange(j0, j1))), shape=(c, width))
        x = sp.csr_array((c, n))
        beta, ys, X, U = [], [], [], []
        for t in range(steps + 1):
            y = x @ Ct
            if source == "v" and t == 0:
                y = y + impulse
            ys.append(sp.csr_array(y))
            b = sp.csr_array((c, n))
            for k in range(2, min(T, t + 1) + 1):
                b = b - beta[t + 1 - k] @ R[k]
            for k in range(1, min(T, t) + 1):
                b = b - ys[t - k] @ N[k]
            beta.append(sp.csr_array(b))
            u = sp.csr_array((c, m))
            for k in range(1, min(T, t + 1) + 1):
                u = u + beta[t + 1 - k] @ M[k]
            for k in range(0, min(T, t) + 1):
                u = u + ys[t - k] @ L[k]
            X.append(x)
            U.append(sp.csr_array(u))
            x = sp.csr_array(x @ At + u @ Bt)
            if source == "w" and t == 0:
                x = x + impulse
        yield j0, j1, X, U


# ------------------------------------------------------------------ lowering

def _lines(b: GraphBuilder, reader, src, src_node, lag, origin, hops_of, latency_of, line_role, link_role,
           link_intent, forward_lag, lag_offset: int = 0):
    """Delay lines for reads (reader node, source signal src, lag); `origin[src]` is the block producing the
    signal, `src_node[src]` its node; cells record their lag + `lag_offset` (the steps spent before the origin:
    the sensing element). A line holds lags latency+1 .. max lag read (unit delays, `line_role`),
    fed by a link (`link_role`, latency lambda(hop), intent `link_intent`) when the source sits elsewhere.
    Chain edges are FORWARD up to the largest lag a forward gain reads (`forward_lag` per read, -1 for a
    predictive read), PREDICTIVE_IFP beyond. Returns the tap block of every read and whether it reads the
    link itself."""
    width = int(src.max(initial=-1)) + 1
    key = reader.astype(np.int64) * max(width, 1) + src
    pairs, pair_of = np.unique(key, return_inverse=True)
    p_reader, p_src = pairs // max(width, 1), pairs % max(width, 1)
    cross = p_reader != src_node[p_src]
    hops = np.zeros(pairs.size, dtype=np.int64)
    if np.any(cross):
        hops[cross] = hops_of(p_reader[cross], src_node[p_src[cross]])
    latency = np.where(cross, latency_of(hops), 0).astype(np.int64)
    max_lag = np.full(pairs.size, -1, dtype=np.int64)
    np.maximum.at(max_lag, pair_of, lag)
    min_lag = np.full(pairs.size, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(min_lag, pair_of, lag)
    early = min_lag < latency
    if np.any(early):
        q = int(np.flatnonzero(early)[0])
        raise GraphError(f"node {p_reader[q]} reads signal {p_src[q]} at lag {min_lag[q]}, but the link from node "
                         f"{src_node[p_src[q]]} ({hops[q]} hops) delivers it only after {latency[q]} step(s); the maps "
                         f"violate the communication-delay support; re-synthesize with the same comm_speed/act_delay")
    fwd = np.full(pairs.size, -1, dtype=np.int64)
    np.maximum.at(fwd, pair_of, forward_lag)
    cq = np.flatnonzero(cross)
    link = np.full(pairs.size, -1, dtype=np.int64)
    link[cq] = b.add_blocks(np.full(cq.size, BlockKind.LINK), p_reader[cq], role=link_role,
                            value=latency[cq].astype(float), source=p_src[cq])
    b.connect_many(origin[p_src[cq]], link[cq], intent=link_intent)
    count = np.maximum(0, max_lag - latency)
    total = int(count.sum())
    starts = np.r_[0, np.cumsum(count)[:-1]].astype(np.int64)
    cell_pair = np.repeat(np.arange(pairs.size), count)
    cell_lag = latency[cell_pair] + 1 + (np.arange(total) - starts[cell_pair])
    cells = b.add_blocks(np.full(total, BlockKind.DELAY), p_reader[cell_pair], role=line_role, source=p_src[cell_pair],
                         lag=cell_lag + lag_offset)
    base = np.zeros(pairs.size, dtype=np.int64)
    if total:
        base[count > 0] = cells[starts[count > 0]]
    head = np.where(link >= 0, link, origin[p_src])

    def tap(pair, at):
        return np.where(at == latency[pair], head[pair], base[pair] + (at - latency[pair] - 1))

    prev = tap(cell_pair, cell_lag - 1)
    intent = np.where(fwd[cell_pair] >= cell_lag, EdgeClass.FORWARD, EdgeClass.PREDICTIVE_IFP)
    from_link = (cell_lag - 1 == latency[cell_pair]) & (link[cell_pair] >= 0)
    intent = np.where(from_link, link_intent, intent)
    b.connect_many(prev, cells, intent=intent)
    taps = tap(pair_of, lag)
    via_link = (lag == latency[pair_of]) & (link[pair_of] >= 0)
    return taps, via_link, int(cq.size), total


def lower_output_feedback(b: GraphBuilder, maps, gains: Gains, plant_block: bool) -> None:
    plant, meas = maps.plant, maps.measurement
    n, m, p = plant.n_states, plant.n_inputs, meas.n_sensors
    sn, an, qn = plant.state_node, plant.actuator_node, meas.sensor_node
    from mesocircuit.synthesis.hops import receiver_hops
    from mesocircuit.synthesis.problem import comm_latency

    problem = maps.problem
    rmax = np.inf if problem.locality is None else problem.locality + 1
    # [reader node, source node]: along the plant's couplings source -> reader when locality_graph is directed
    table = receiver_hops(plant, problem.directed, None if not np.isfinite(rmax) else rmax)

    def hops_of(r, c):
        vals = np.asarray(table[r, c]).ravel().astype(np.int64)
        if np.any(vals == 0):
            raise GraphError("a gain connects nodes beyond the support radius; the maps break section 9's supports")
        return vals - 1

    def latency_of(h):
        return comm_latency(h, problem.comm_speed, problem.act_delay).astype(np.int64)

    # the plant, the x sensors that C reads, the measurement summers y_q with their C gains
    pid = b.add_block(BlockKind.PLANT, -1) if plant_block else None
    Cc = sp.coo_array(meas.C)
    read = unique(Cc.col.astype(np.int64))
    sensors = np.full(n, -1, dtype=np.int64)
    sensors[read] = b.add_blocks(np.full(read.size, BlockKind.SENSOR), sn[read], index=read, source=read)
    if plant_block:
        b.connect_many(np.full(read.size, pid), sensors[read], src_port=read, intent=EdgeClass.PLANT)
    ysum = b.add_blocks(np.full(p, BlockKind.SUMMER), qn, role=Role.Y, index=np.arange(p))
    cg = b.add_blocks(np.full(Cc.nnz, BlockKind.GAIN), qn[Cc.row], role=Role.C_GAIN, value=Cc.data,
                      index=Cc.row, source=Cc.col, k=0, lag=0)
    b.connect_many(sensors[Cc.col], cg, intent=EdgeClass.PLANT)
    b.connect_many(cg, ysum[Cc.row], intent=EdgeClass.PLANT)
    # with a sensing delay s each y_q reaches its node's controller through a latency-s element (section 3, as
    # state feedback's sensors do): beta and its lines run s steps behind, consistently
    s = int(problem.sense_delay)
    ysensed = _build.sensed(b, maps, ysum, EdgeClass.FORWARD, node=qn)
    # beta summers (every state), actuator summers and actuators (those with an M or L gain)
    beta = b.add_blocks(np.full(n, BlockKind.SUMMER), sn, role=Role.BETA, index=np.arange(n))
    used = unique(gains.row[(gains.matrix == M_) | (gains.matrix == L_)])
    usum = b.add_blocks(np.full(used.size, BlockKind.SUMMER), an[used], role=Role.U, index=used)
    acts = b.add_blocks(np.full(used.size, BlockKind.ACTUATOR), an[used], index=used)
    b.connect_many(usum, acts, intent=EdgeClass.FORWARD)
    if plant_block:
        b.connect_many(acts, np.full(used.size, pid), dst_port=used, intent=EdgeClass.PLANT)
    u_of = np.full(m, -1, dtype=np.int64)
    u_of[used] = usum
    on_beta = (gains.matrix == R_) | (gains.matrix == M_)
    to_beta = (gains.matrix == R_) | (gains.matrix == N_)
    row_node = np.where(to_beta, sn[np.minimum(gains.row, n - 1)], an[np.minimum(gains.row, m - 1)])
    # lags from the lines' origins (beta, y after its sensing element): R(k) k - 1 and N(k) k feed beta, which runs
    # s behind; M(k) reads beta(t + 1 - k) = lag k - 1 - s, L(k) y(t - k) = lag k - s of the sensed y (the supports
    # keep both >= the link latency)
    lag = np.where(on_beta, gains.k - 1, gains.k).astype(np.int64) - np.where(to_beta, 0, s)
    from mesocircuit.realizations.size import check_graph_size

    check_graph_size(problem, blocks=b.n_blocks + 3 * gains.size, edges=b.n_edges + 4 * gains.size,
                     gains=gains.size, candidates=gains.size + (b.provenance.gains_dropped or 0),
                     tol=b.provenance.tol or 0.0)
    ids = np.empty(gains.size, dtype=np.int64)
    for mask, origin, src_node, line_role, link_role, link_intent, offset in (
            (on_beta, beta, sn, Role.LINE, Role.LINK, EdgeClass.COMMUNICATIVE_IFP, 0),
            (~on_beta, ysensed, qn, Role.Y_LINE, Role.Y_LINK, EdgeClass.FORWARD, s)):
        sel = np.flatnonzero(mask)
        g = gains.subset(sel)
        forward = ~((g.matrix == R_))
        taps, via_link, _, _ = _lines(b, row_node[sel], g.col, src_node, lag[sel], origin, hops_of, latency_of,
                                      line_role, link_role, link_intent, np.where(forward, lag[sel], -1), offset)
        role = np.select([g.matrix == R_, g.matrix == M_, g.matrix == N_], [Role.R_GAIN, Role.M_GAIN, Role.N_GAIN],
                         Role.L_GAIN)
        blocks = b.add_blocks(np.full(g.size, BlockKind.GAIN), row_node[sel], role=role, value=g.value, index=g.row,
                              source=g.col, k=g.k, lag=lag[sel] + offset)
        ids[sel] = blocks
        tap_intent = np.where(g.matrix == R_, EdgeClass.PREDICTIVE_IFP, EdgeClass.FORWARD)
        b.connect_many(taps, blocks, intent=np.where(via_link, link_intent, tap_intent))
        into_beta = (g.matrix == R_) | (g.matrix == N_)
        dest = np.where(into_beta, beta[np.minimum(g.row, n - 1)], u_of[np.minimum(g.row, m - 1)])
        b.connect_many(blocks, dest, sign=np.where(into_beta, -1, 1), intent=tap_intent)


# ------------------------------------------------------------------ compiling (compile_maps, the one entry)

def compile_output_feedback(maps, tol: float = DEFAULT_TOL, plant_block: bool = True):
    """Deprecated: `compile_maps(maps, tol, plant_block)` (the one compile entry, which finds this realization
    for OutputFeedbackMaps through the registry); state-feedback maps are refused here as before."""
    from mesocircuit.realizations.compile import compile_maps

    return compile_maps(maps, tol=tol, plant_block=plant_block, realization=Realization.OUTPUT_FEEDBACK.value)


def _price(maps, kept: Gains) -> float:
    plant, meas, T = maps.plant, maps.measurement, maps.horizon
    err = 0.0
    for source, fx, fu in (("w", maps.R, maps.M), ("v", maps.N, maps.L)):
        for j0, j1, X, U in outfb_response(plant.A, plant.B, meas.C, kept, T, T, source):
            for k in range(T + 1):
                for got, want in ((X[k], fx[k]), (U[k], fu[k])):
                    diff = sp.csr_array(got - sp.csr_array(want).T[j0:j1])
                    err = max(err, float(np.abs(diff.data).max(initial=0.0)))
    return err


# ------------------------------------------------------------------ read-back and health

def measurement_of_graph(graph):
    """(C as CSR p x n, sensor_node) read off the graph's y summers and C gains."""
    y = np.flatnonzero((graph.kind == BlockKind.SUMMER) & (graph.role == Role.Y))
    if y.size == 0:
        raise InputError("the graph has no measurement summers (role Y); it is not an output-feedback graph")
    p = int(graph.index[y].max()) + 1
    cg = np.flatnonzero((graph.kind == BlockKind.GAIN) & (graph.role == Role.C_GAIN))
    C = sp.csr_array((graph.value[cg].astype(float), (graph.index[cg].astype(np.int64),
                                                       graph.source[cg].astype(np.int64))), shape=(p, graph.n_states))
    node = np.full(p, -1, dtype=np.int64)
    node[graph.index[y]] = graph.node[y]
    return C, node


def outfb_health(graph):
    """HealthReport of the loop an output-feedback graph implements, from its kept gains and its C: the
    radius of the polynomial loop over s = [x; beta] (realizations/output_feedback_loop.py's `loop_health`)."""
    C, _ = measurement_of_graph(graph)
    return loop_health(graph.plant, C, REALIZATION.read_gains(graph), int(graph.provenance.horizon),
                       graph.provenance.fir)


def outfb_statespace(gains: Gains, C, T: int, n: int, m: int):
    """(A, B, C, D) dense, of the controller from y (p) to u (m): its state is the history
    xi(t) = (beta(t-1) .. beta(t-T+1), y(t-1) .. y(t-T)); beta(t) = F xi(t) with
    F = [-R(2) .. -R(T) | -N(1) .. -N(T)], u(t) = M(1) beta(t) + [M(2) .. M(T) | L(1) .. L(T)] xi(t) + L(0) y(t),
    so D = L(0), C = M(1) F + [M(2..T) | L(1..T)], and A shifts both histories (beta's first block row F,
    y's first block row fed by B = I)."""
    p = C.shape[0]
    R = [r.toarray() for r in gains.elements(R_, T + 1, n, n)]
    M = [x.toarray() for x in gains.elements(M_, T + 1, m, n)]
    N = [x.toarray() for x in gains.elements(N_, T + 1, n, p)]
    L = [x.toarray() for x in gains.elements(L_, T + 1, m, p)]
    nb, ny = n * max(T - 1, 0), p * T
    F = np.hstack([-R[k] for k in range(2, T + 1)] + [-N[k] for k in range(1, T + 1)]) if T >= 1 \
        else np.zeros((n, 0))
    Ak = np.zeros((nb + ny, nb + ny))
    if nb:
        Ak[:n] = F
        Ak[n:nb, :nb - n] = np.eye(nb - n)
    if ny > p:
        Ak[nb + p:, nb:nb + ny - p] = np.eye(ny - p)
    Bk = np.zeros((nb + ny, p))
    Bk[nb:nb + p] = np.eye(p)
    Ck = M[1] @ F + np.hstack([M[k] for k in range(2, T + 1)] + [L[k] for k in range(1, T + 1)]) if T >= 1 \
        else np.zeros((m, 0))
    return Ak, Bk, Ck, L[0].copy()


class OutputFeedbackRealization(RealizationBase):
    name = Realization.OUTPUT_FEEDBACK
    method = Method.SLS
    gain_roles = OUTFB_GAIN_ROLES
    # what it reads off the maps beyond MAPS_PROTOCOL (realizations/base.py): OutputFeedbackMaps
    maps_needs = ("measurement", "N", "L", "supports")
    maps_title = "OutputFeedbackMaps (from synthesize_output_feedback)"
    # its consumers' own parts are registered in their layers (analysis/outfb_report.py, viewer/outfb.py,
    # ccode/outfb.py, experiments/compare_outfb.py), each imported by its package

    def check_maps(self, maps) -> None:
        if not hasattr(maps, "measurement"):
            raise InputError("the output-feedback realization builds OutputFeedbackMaps (synthesize_output_feedback);"
                             " these are state-feedback maps: choose realization patch, or feedback = 'output'")
        from mesocircuit.realizations.size import check_horizon

        check_horizon(maps.horizon)

    def impulse_sources(self, maps, gains: Gains, horizon: int, steps: int) -> list:
        """Unit impulses in w (weighted sigma_w^2) and in v (weighted sigma_v^2, when sigma_v > 0) through this
        realization's equations with the plant (outfb_response)."""
        plant, meas, T = maps.plant, maps.measurement, horizon
        sources = [(float(meas.sigma_w) ** 2, outfb_response(plant.A, plant.B, meas.C, gains, T, steps, "w"))]
        if meas.sigma_v > 0:
            sources.append((float(meas.sigma_v) ** 2, outfb_response(plant.A, plant.B, meas.C, gains, T, steps, "v")))
        return sources

    def realization_error(self, maps, kept: Gains) -> float:
        """The tolerance's price: the kept gains' response to impulses in w against R, M and in v against N, L."""
        return _price(maps, kept)

    def candidate_gains(self, maps) -> Gains:
        if not hasattr(maps, "measurement"):
            raise InputError("the output-feedback realization builds OutputFeedbackMaps (synthesize_output_feedback);"
                             " these are state-feedback maps: choose realization patch, or feedback = 'output'")
        return outfb_candidate_gains(maps)

    def lower(self, b: GraphBuilder, maps, gains: Gains, plant_block: bool) -> None:
        lower_output_feedback(b, maps, gains, plant_block)

    def response(self, A, B, gains: Gains, horizon: int, steps: int, chunk: int = 4096, C=None, source: str = "w"):
        if C is None:
            raise InputError("the output-feedback response needs the measurement matrix C")
        return outfb_response(A, B, C, gains, horizon, steps, source, chunk)

    def response_of(self, A, B, R, M, K, steps: int, transposed: bool = False, chunk: int = 4096):
        raise InputError("the output-feedback response needs N, L and C too; use outfb_response")

    def health(self, graph):
        return outfb_health(graph)

    def statespace_size(self, n: int, m: int, T: int, p: int = 0) -> int:
        return n * max(T - 1, 0) + p * T

    def statespace_size_of_graph(self, graph) -> int:
        """States of statespace_of_graph's controller (checked against interop's limit before it is built)."""
        return self.statespace_size(graph.n_states, graph.n_inputs, int(graph.provenance.horizon),
                                    measurement_of_graph(graph)[0].shape[0])

    def statespace_of_graph(self, graph):
        """(A, B, C, D, input names, output names) of the controller y -> u, from the graph's kept gains and C
        (interop.to_statespace)."""
        T = int(graph.provenance.horizon)
        C, _ = measurement_of_graph(graph)
        A, B, Ck, D = outfb_statespace(self.read_gains(graph), C, T, graph.n_states, graph.n_inputs)
        return A, B, Ck, D, [f"y[{q}]" for q in range(C.shape[0])], [f"u[{p}]" for p in range(graph.n_inputs)]


REALIZATION = register(OutputFeedbackRealization())


# the keys of an output-feedback --maps file, with what each holds (index k first; 0-based node numbers)
OUTFB_MAPS_KEYS = {
    "R": "(T+1, n, n): x = R w, R(0) = 0, R(1) = I",
    "N": "(T+1, n, p): x = N v, N(0) = 0",
    "M": "(T+1, m, n): u = M w, M(0) = 0",
    "L": "(T+1, m, p): u = L v (L(0): u(t) reads y(t))",
    "k": "(T+1,): the spectral index 0..T of the first axis",
    "C": "(p, n): y = C x + v, the measurement",
    "sensor_node": "(p,): the node of each sensor (row of C)",
    "state_node": "(n,): the node of each state",
    "actuator_node": "(m,): the node of each actuator",
    "sigma_w": "(): standard deviation of the process noise w",
    "sigma_v": "(): standard deviation of the measurement noise v",
    "h2_cost": "(): section 9's H2 of these maps (independent noises, stacked)",
}


def output_feedback_maps_npz(maps, limit: int = 2 * 2**30) -> bytes:
    """The four output-feedback maps as .npz bytes: the keys of OUTFB_MAPS_KEYS (R, N, M, L dense, index k
    first, beside C and the node maps, as pipeline.maps_npz writes R and M of state feedback). Refused, before
    anything dense is built, above `limit` bytes (pipeline.MAPS_EXPORT_LIMIT, the size maps_npz refuses)."""
    T, n, m = maps.horizon, maps.plant.n_states, maps.plant.n_inputs
    p = maps.measurement.n_sensors
    size = (T + 1) * (n * n + n * p + m * n + m * p) * 8
    if size > limit:
        raise InputError(f"--maps would write dense arrays of {size / 2**30:.1f} GiB ((T+1) x n x (n + p) with "
                         f"n = {n}, p = {p}); export a smaller instance, or use --graph-json (the kept gains) instead")
    import io

    def dense(mats, rows, cols):
        return np.stack([sp.csr_array(x).toarray() for x in mats]).reshape(T + 1, rows, cols)

    meas = maps.measurement
    arrays = {"R": dense(maps.R, n, n), "N": dense(maps.N, n, p), "M": dense(maps.M, m, n),
              "L": dense(maps.L, m, p), "k": np.arange(T + 1), "C": sp.csr_array(meas.C).toarray(),
              "sensor_node": np.asarray(meas.sensor_node, dtype=np.int64),
              "state_node": maps.plant.state_node, "actuator_node": maps.plant.actuator_node,
              "sigma_w": np.float64(meas.sigma_w), "sigma_v": np.float64(meas.sigma_v),
              "h2_cost": np.float64(maps.h2_cost)}
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


register_hook(Realization.OUTPUT_FEEDBACK, "pipeline.maps_npz", output_feedback_maps_npz)   # --maps of its maps
