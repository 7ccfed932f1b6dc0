"""Lowering of solved closed-loop maps to the per-node block graph (DESIGN.md section 4).

SLS:      per state i a delta-hat summer (x_i +, x-hat_i -) and, if any R gain survives, an x-hat
          summer; per (reading node v, source state j) one shared delay line tapped only at the
          lags read (R(k) reads lag k-1 for k >= 2, M(k) reads lag k-1 for k >= 1); a link j -> v
          with latency lambda(hop) when v is not j's node; a summer and an actuator per actuator.
M-Design: disturbance sensors w_j and delay lines; u(t) = sum_k M(k) w(t-k) (forward only).
LQR:      sensors and static gains u = K x, with a latency-0 link per cross-node (reader, source).

Construction is vectorized: blocks of one kind are added as one array, edges likewise.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from mesocircuit.arrays import unique
from mesocircuit.compiler.size import check_graph_size
from mesocircuit.errors import GraphError, InputError
from mesocircuit.graph.execute import realization_response
from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, Role, SignalGraph
from mesocircuit.graph.meta import PlantInfo, Provenance
from mesocircuit.synthesis.maps import ClosedLoopMaps

__all__ = ["compile_maps", "CompiledController", "DEFAULT_TOL", "check_tol"]

# gains with |g| <= DEFAULT_TOL * max|g| are not emitted: far below any physical significance,
# yet it removes the solver's round-off dust (entries of order 1e-17) from the realized counts
DEFAULT_TOL = 1e-10


@dataclass(frozen=True, eq=False)
class CompiledController:
    """The compiled graph, the closed-loop `maps` it realizes (they travel beside the graph: the
    passes that need them take them as an argument), and what the tolerance cost: gains kept and
    dropped, and the largest deviation (over k <= T, every impulse) of the realized closed loop from
    the designed maps."""

    graph: SignalGraph
    maps: ClosedLoopMaps
    tol: float
    gains_kept: int
    gains_dropped: int
    realization_error: float
    max_gain: float

    def __repr__(self) -> str:  # one line, for notebooks and logs (mesocircuit.notebook)
        from mesocircuit.notebook import compiled_repr

        return compiled_repr(self)

    def view(self, node: int | None = None):
        """A Drawing (shown as SVG in a notebook; .save(path), .source): the network view, or
        `node`'s full mesocircuit."""
        from mesocircuit.notebook import drawing

        return drawing(self.graph, node=node)

    def _repr_html_(self) -> str:  # notebooks show the interactive viewer (mesocircuit.viewer)
        from mesocircuit.viewer import notebook_iframe

        return notebook_iframe(self)

    def _repr_svg_(self) -> str | None:  # the network view (None, i.e. text, when too large to draw)
        from mesocircuit.notebook import network_svg_or_none

        return network_svg_or_none(self.graph)


def compile_maps(maps: ClosedLoopMaps, tol: float = DEFAULT_TOL, plant_block: bool = True) -> CompiledController:
    """Lower `maps` (from synthesize) to a frozen SignalGraph, dropping gains at or below tol."""
    if not isinstance(maps, ClosedLoopMaps):
        raise InputError(f"compile_maps needs ClosedLoopMaps (from synthesize), got {type(maps).__name__}")
    tol = check_tol(tol)
    _check_maps(maps)
    method = maps.method
    if method not in _LOWERINGS:
        raise InputError(f"maps of method {method!r} cannot be compiled; compile_maps lowers "
                         f"{', '.join(sorted(_LOWERINGS))}")
    gains = _collect_gains(maps)
    max_gain = float(np.abs(gains.value).max(initial=0.0))
    keep = np.abs(gains.value) > tol * max_gain
    if max_gain == 0.0:
        keep[:] = False
    kept = gains.subset(keep)
    dropped = int(np.count_nonzero(~keep))
    builder = GraphBuilder(_plant_info(maps), replace(_provenance(maps, tol), gains_dropped=dropped))
    _LOWERINGS[method](builder, maps, kept, plant_block)
    error = _realization_error(maps, kept)
    builder.provenance = replace(builder.provenance, realization_error=error)
    graph = builder.build()
    return CompiledController(graph=graph, maps=maps, tol=float(tol), gains_kept=int(keep.sum()),
                              gains_dropped=dropped, realization_error=error,
                              max_gain=max_gain)


# ------------------------------------------------------------------ gains

@dataclass
class _Gains:
    """All candidate gains: matrix 0 = R, 1 = M (or K); row (state or actuator), col (source state)."""

    matrix: np.ndarray
    k: np.ndarray
    row: np.ndarray
    col: np.ndarray
    value: np.ndarray

    def subset(self, mask) -> "_Gains":
        return _Gains(self.matrix[mask], self.k[mask], self.row[mask], self.col[mask], self.value[mask])


def check_tol(tol) -> float:
    """The compile tolerance as a float, or InputError: a number in [0, 1), relative to the largest
    gain (the one place this is checked; the spec parser calls it too)."""
    if isinstance(tol, (bool, np.bool_)) or not (isinstance(tol, (int, float, np.integer, np.floating))
                                                  and np.isfinite(tol) and 0 <= tol < 1):
        raise InputError(f"tol must be a number in [0, 1) (relative to the largest gain), got {tol!r}")
    return float(tol)


def _check_maps(maps: ClosedLoopMaps) -> None:
    from mesocircuit.compiler.size import check_horizon

    n, m = maps.n_states, maps.n_inputs
    check_horizon(maps.horizon)
    if len(maps.R) != len(maps.M):
        raise InputError(f"R has {len(maps.R)} spectral elements but M has {len(maps.M)}; both need T+1")
    for k, (r, mm) in enumerate(zip(maps.R, maps.M)):
        if r.shape != (n, n):
            raise InputError(f"R({k}) has shape {r.shape}, expected ({n}, {n})")
        if mm.shape != (m, n):
            raise InputError(f"M({k}) has shape {mm.shape}, expected ({m}, {n})")
        for name, mat in (("R", r), ("M", mm)):
            if not np.all(np.isfinite(mat.data)):
                raise InputError(f"{name}({k}) contains NaN or inf; re-run synthesis or fix the maps")
    if maps.method == "lqr":
        if maps.K is None or maps.K.shape != (m, n) or not np.all(np.isfinite(maps.K)):
            raise InputError(f"LQR maps need a finite gain K of shape ({m}, {n})")


def _collect_gains(maps: ClosedLoopMaps) -> _Gains:
    parts = []
    if maps.method == "lqr":
        K = sp.coo_array(sp.csr_array(maps.K))
        parts.append((1, 0, K))
    else:
        T = maps.horizon
        if maps.method == "sls":
            # R(1) cancels in the realization (z R - I) and R(0) = 0; M-Design uses no R gains
            for k in range(2, T + 1):
                parts.append((0, k, sp.coo_array(maps.R[k])))
        first_m = 0 if maps.method == "mdesign" else 1
        for k in range(first_m, T + 1):
            parts.append((1, k, sp.coo_array(maps.M[k])))
    matrix, ks, rows, cols, vals = [], [], [], [], []
    for which, k, coo in parts:
        nz = coo.data != 0
        matrix.append(np.full(nz.sum(), which, np.int8))
        ks.append(np.full(nz.sum(), k, np.int16))
        rows.append(coo.row[nz].astype(np.int64))
        cols.append(coo.col[nz].astype(np.int64))
        vals.append(coo.data[nz])
    g = _Gains(*(np.concatenate(x) if x else np.zeros(0) for x in (matrix, ks, rows, cols, vals)))
    order = np.lexsort((g.row, g.col, g.k, g.matrix))
    return g.subset(order)


def _plant_info(maps: ClosedLoopMaps) -> PlantInfo:
    plant = maps.plant
    return PlantInfo(n_states=plant.n_states, n_inputs=plant.n_inputs, n_nodes=plant.n_nodes,
                     state_node=plant.state_node, actuator_node=plant.actuator_node, A=plant.A, B=plant.B)


def _provenance(maps: ClosedLoopMaps, tol: float) -> Provenance:
    problem = maps.problem
    return Provenance(method=maps.method, horizon=maps.horizon, fir=bool(problem.fir), locality=problem.locality,
                      comm_speed=problem.comm_speed, act_delay=problem.act_delay,
                      sense_delay=int(problem.sense_delay), tol=float(tol))


# ------------------------------------------------------------------ shared pieces

def _add_plant_and_sensors(b: GraphBuilder, maps: ClosedLoopMaps, kind: BlockKind, plant_block: bool):
    plant = maps.plant
    n = plant.n_states
    pid = b.add_block(BlockKind.PLANT, -1) if plant_block else None
    sensors = b.add_blocks(np.full(n, kind), plant.state_node, index=np.arange(n), source=np.arange(n))
    if plant_block:
        port = np.arange(n) + (n if kind == BlockKind.DIST_SENSOR else 0)
        b.connect_many(np.full(n, pid), sensors, src_port=port, intent=EdgeClass.PLANT)
    return pid, sensors


def _sensed(b: GraphBuilder, maps: ClosedLoopMaps, sensors: np.ndarray, intent) -> np.ndarray:
    """With a sensing delay s (DESIGN.md section 3) every sensor reaches its own node's controller
    through a latency-s element (a link at the node, role SENSE; its s steps count as memory). Returns
    the blocks the controller reads the sensed signals from."""
    s = maps.problem.sense_delay
    if s == 0:
        return sensors
    plant = maps.plant
    n = plant.n_states
    late = b.add_blocks(np.full(n, BlockKind.LINK), plant.state_node, role=Role.SENSE, value=np.full(n, float(s)),
                        source=np.arange(n))
    b.connect_many(sensors, late, intent=intent)
    return late


def _add_actuators(b: GraphBuilder, maps: ClosedLoopMaps, gains: _Gains, pid, plant_block: bool):
    """A summer and an actuator block for every actuator with at least one M (or K) gain."""
    plant = maps.plant
    used = unique(gains.row[gains.matrix == 1])
    summers = b.add_blocks(np.full(used.size, BlockKind.SUMMER), plant.actuator_node[used], role=Role.U,
                           index=used)
    acts = b.add_blocks(np.full(used.size, BlockKind.ACTUATOR), plant.actuator_node[used], index=used)
    b.connect_many(summers, acts, intent=EdgeClass.FORWARD)
    if plant_block:
        b.connect_many(acts, np.full(used.size, pid), dst_port=used, intent=EdgeClass.PLANT)
    summer_of = np.full(plant.n_inputs, -1, dtype=np.int64)
    summer_of[used] = summers
    return summer_of


@dataclass
class _Lines:
    """Delay lines, one per (reading node, source state) pair."""

    pair_reader: np.ndarray
    pair_source: np.ndarray
    latency: np.ndarray
    link: np.ndarray         # link block id (-1 when the source lives at the reader)
    cell_base: np.ndarray    # id of the cell holding lag latency + 1
    link_ifp: np.ndarray     # the link carries internal feedback: every edge out of it is communicative

    def tap(self, pair: np.ndarray, lag: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """Block whose output is the source signal at `lag` for each (pair, lag)."""
        at_link = lag == self.latency[pair]
        tap = self.cell_base[pair] + (lag - self.latency[pair] - 1)
        direct = np.where(self.link[pair] >= 0, self.link[pair], origin[self.pair_source[pair]])
        return np.where(at_link, direct, tap)


def _add_lines(b: GraphBuilder, maps: ClosedLoopMaps, reader, source, lag, origin, ifp_source: np.ndarray,
               forward_lag: np.ndarray | None, lag_offset: int = 0) -> tuple[_Lines, np.ndarray]:
    """Links and delay cells for the reads (reader node, source state, lag). `origin[j]` is the block
    producing source j's signal; `ifp_source[j]` says whether that signal depends on internal feedback
    (a delta-hat with an x-hat behind it), which makes its links communicative IFPs. Returns the lines
    and the pair index of every read."""
    plant = maps.plant
    n = plant.n_states
    key = reader.astype(np.int64) * n + source
    pairs, pair_of_read = np.unique(key, return_inverse=True)
    pair_reader, pair_source = pairs // n, pairs % n
    src_node = plant.state_node[pair_source]
    cross = pair_reader != src_node
    hops = np.zeros(pairs.size, dtype=np.int64)
    if np.any(cross) and maps.method != "lqr":
        hops[cross] = maps.pair_hops(pair_reader[cross], src_node[cross])
    latency = maps.comm_latency(hops)
    max_lag = np.full(pairs.size, -1, dtype=np.int64)
    np.maximum.at(max_lag, pair_of_read, lag)
    min_lag = np.full(pairs.size, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(min_lag, pair_of_read, lag)
    early = min_lag < latency
    if np.any(early):
        q = int(np.flatnonzero(early)[0])
        raise GraphError(
            f"node {pair_reader[q]} reads state {pair_source[q]}'s signal at lag {min_lag[q]}, but the link "
            f"from node {src_node[q]} ({hops[q]} hops) delivers it only after {latency[q]} step(s); the maps "
            f"violate the communication-delay support; re-synthesize with the same comm_speed/act_delay")
    # a link whose signal has no x-hat behind it carries sensed information: it is on a forward path
    # when some M gain reads the line, otherwise only on the reader's predictive path (R gains)
    link_ifp = ifp_source[pair_source]
    on_forward = np.ones(pairs.size, dtype=bool) if forward_lag is None else forward_lag >= 0
    comm = np.where(link_ifp, EdgeClass.COMMUNICATIVE_IFP,
                    np.where(on_forward, EdgeClass.FORWARD, EdgeClass.PREDICTIVE_IFP)).astype(np.int8)
    cq = np.flatnonzero(cross)
    count = np.maximum(0, max_lag - latency)
    total = int(count.sum())
    # the graph's size is now known: a link per cross pair, the delay cells, and per gain a block, its
    # tap and its output edge (plus a cell-chain edge per cell); refuse before building any of it
    dropped, tol = b.provenance.gains_dropped or 0, b.provenance.tol or 0.0
    check_graph_size(maps.problem, blocks=b.n_blocks + cq.size + total + lag.size,
                     edges=b.n_edges + cq.size + total + 2 * lag.size, gains=int(lag.size),
                     candidates=int(lag.size) + dropped, tol=tol)
    # links
    link = np.full(pairs.size, -1, dtype=np.int64)
    link[cq] = b.add_blocks(np.full(cq.size, BlockKind.LINK), pair_reader[cq], role=Role.LINK,
                            value=latency[cq].astype(float), source=pair_source[cq])
    b.connect_many(origin[pair_source[cq]], link[cq], intent=comm[cq])
    # delay cells: lags latency+1 .. max_lag
    starts = np.r_[0, np.cumsum(count)[:-1]]
    cell_pair = np.repeat(np.arange(pairs.size), count)
    cell_lag = latency[cell_pair] + 1 + (np.arange(total) - starts[cell_pair])
    cells = b.add_blocks(np.full(total, BlockKind.DELAY), pair_reader[cell_pair], role=Role.LINE,
                         source=pair_source[cell_pair], lag=cell_lag + lag_offset)
    cell_base = np.zeros(pairs.size, dtype=np.int64)
    if total:
        cell_base[count > 0] = cells[starts[count > 0]]
    lines = _Lines(pair_reader, pair_source, latency, link, cell_base, link_ifp)
    # chain: the tap at lag l-1 feeds the cell holding lag l
    prev = lines.tap(cell_pair, cell_lag - 1, origin)
    from_link = (cell_lag - 1 == latency[cell_pair]) & (link[cell_pair] >= 0)
    if forward_lag is None:
        chain_intent = np.full(total, EdgeClass.FORWARD)
    else:
        feeds_forward = forward_lag[cell_pair] >= cell_lag
        chain_intent = np.where(feeds_forward, EdgeClass.FORWARD, EdgeClass.PREDICTIVE_IFP)
    chain_intent = np.where(from_link & link_ifp[cell_pair], EdgeClass.COMMUNICATIVE_IFP, chain_intent)
    b.connect_many(prev, cells, intent=chain_intent)
    return lines, pair_of_read


def _add_gain_blocks(b, maps, gains: _Gains, lines: _Lines, pair_of_read, lag, origin, role, dest_of_row,
                     tap_intent, out_intent, lag_offset: int = 0):
    """Gain blocks reading their line taps and feeding their row's summer. `lag` is counted from the
    lines' origin; a gain records lag + `lag_offset` (the steps spent before the origin: sensing)."""
    plant = maps.plant
    node = np.where(gains.matrix == 0, plant.state_node[np.minimum(gains.row, plant.n_states - 1)],
                    plant.actuator_node[np.minimum(gains.row, plant.n_inputs - 1)])
    ids = b.add_blocks(np.full(gains.value.size, BlockKind.GAIN), node, role=role, value=gains.value,
                       index=gains.row, source=gains.col, k=gains.k, lag=lag + lag_offset)
    taps = lines.tap(pair_of_read, lag, origin)
    via_link = (lag == lines.latency[pair_of_read]) & (lines.link[pair_of_read] >= 0)
    b.connect_many(taps, ids, intent=np.where(via_link & lines.link_ifp[pair_of_read], EdgeClass.COMMUNICATIVE_IFP,
                                              tap_intent))
    b.connect_many(ids, dest_of_row[gains.row], intent=out_intent)
    return ids


# ------------------------------------------------------------------ SLS

def _lower_sls(b: GraphBuilder, maps: ClosedLoopMaps, gains: _Gains, plant_block: bool) -> None:
    plant = maps.plant
    n = plant.n_states
    pid, sensors = _add_plant_and_sensors(b, maps, BlockKind.SENSOR, plant_block)
    delta = b.add_blocks(np.full(n, BlockKind.SUMMER), plant.state_node, role=Role.DELTA,
                         index=np.arange(n), source=np.arange(n))
    # x_j -> delta-hat_j is on a forward path when some M gain reads delta-hat_j; when only R gains do,
    # x_j reaches the actuators only through other nodes' x-hat: it is then part of the predictive IFP
    read_by_m = np.zeros(n, dtype=bool)
    read_by_m[gains.col[gains.matrix == 1]] = True
    read_by_r = np.zeros(n, dtype=bool)
    read_by_r[gains.col[gains.matrix == 0]] = True
    sensed = np.where(read_by_r & ~read_by_m, EdgeClass.PREDICTIVE_IFP, EdgeClass.FORWARD).astype(np.int8)
    b.connect_many(_sensed(b, maps, sensors, sensed), delta, sign=1, intent=sensed)
    r_rows = unique(gains.row[gains.matrix == 0])
    xhat = b.add_blocks(np.full(r_rows.size, BlockKind.SUMMER), plant.state_node[r_rows], role=Role.XHAT,
                        index=r_rows)
    b.connect_many(xhat, delta[r_rows], sign=-1, intent=EdgeClass.PREDICTIVE_IFP)
    xhat_of = np.full(n, -1, dtype=np.int64)
    xhat_of[r_rows] = xhat
    u_of = _add_actuators(b, maps, gains, pid, plant_block)

    is_r = gains.matrix == 0
    reader = np.where(is_r, plant.state_node[np.minimum(gains.row, n - 1)],
                      plant.actuator_node[np.minimum(gains.row, plant.n_inputs - 1)])
    # delta-hat and x-hat run s steps behind real time: R(k) reads lag k - 1 of delta-hat, M(k) reads
    # delta-hat(t + 1 - k) = lag k - 1 - s (the sensing-delay support keeps it >= the link latency)
    lag = gains.k.astype(np.int64) - 1 - np.where(is_r, 0, maps.problem.sense_delay)
    # the largest lag an M gain reads on each line decides whether a cell is on a forward path
    lines_probe = unique(reader.astype(np.int64) * n + gains.col)
    fwd_lag = np.full(lines_probe.size, -1, dtype=np.int64)
    pair_idx = np.searchsorted(lines_probe, reader.astype(np.int64) * n + gains.col)
    np.maximum.at(fwd_lag, pair_idx[~is_r], lag[~is_r])
    has_xhat = np.zeros(n, dtype=bool)
    has_xhat[r_rows] = True
    lines, pair_of_read = _add_lines(b, maps, reader, gains.col, lag, delta, ifp_source=has_xhat,
                                     forward_lag=fwd_lag)
    for mask, role, dest, tap_intent in ((is_r, Role.R_GAIN, xhat_of, EdgeClass.PREDICTIVE_IFP),
                                         (~is_r, Role.M_GAIN, u_of, EdgeClass.FORWARD)):
        _add_gain_blocks(b, maps, gains.subset(mask), lines, pair_of_read[mask], lag[mask], delta, role, dest,
                         tap_intent=tap_intent, out_intent=tap_intent)


# ------------------------------------------------------------------ M-Design

def _lower_mdesign(b: GraphBuilder, maps: ClosedLoopMaps, gains: _Gains, plant_block: bool) -> None:
    plant = maps.plant
    pid, sensors = _add_plant_and_sensors(b, maps, BlockKind.DIST_SENSOR, plant_block)
    sensors = _sensed(b, maps, sensors, EdgeClass.FORWARD)
    u_of = _add_actuators(b, maps, gains, pid, plant_block)
    reader = plant.actuator_node[gains.row]
    lag = gains.k.astype(np.int64) - maps.problem.sense_delay  # u(t) = sum_k M(k) w(t - k), w sensed s late
    # the sensing element sits before the lines: blocks record their lag from the sensor itself
    s = maps.problem.sense_delay
    lines, pair_of_read = _add_lines(b, maps, reader, gains.col, lag, sensors,
                                     ifp_source=np.zeros(plant.n_states, dtype=bool), forward_lag=None, lag_offset=s)
    _add_gain_blocks(b, maps, gains, lines, pair_of_read, lag, sensors, Role.M_GAIN, u_of,
                     tap_intent=EdgeClass.FORWARD, out_intent=EdgeClass.FORWARD, lag_offset=s)


# ------------------------------------------------------------------ LQR

def _lower_lqr(b: GraphBuilder, maps: ClosedLoopMaps, gains: _Gains, plant_block: bool) -> None:
    plant = maps.plant
    pid, sensors = _add_plant_and_sensors(b, maps, BlockKind.SENSOR, plant_block)
    u_of = _add_actuators(b, maps, gains, pid, plant_block)
    reader = plant.actuator_node[gains.row]
    lag = np.zeros(gains.value.size, dtype=np.int64)
    lines, pair_of_read = _add_lines(b, maps, reader, gains.col, lag, sensors,
                                     ifp_source=np.zeros(plant.n_states, dtype=bool), forward_lag=None)
    _add_gain_blocks(b, maps, gains, lines, pair_of_read, lag, sensors, Role.K_GAIN, u_of,
                     tap_intent=EdgeClass.FORWARD, out_intent=EdgeClass.FORWARD)


_LOWERINGS = {"sls": _lower_sls, "mdesign": _lower_mdesign, "lqr": _lower_lqr}


# ------------------------------------------------------------------ price of the tolerance

def _kept_rows(maps: ClosedLoopMaps, gains: _Gains):
    """The kept R(k)^T, M(k)^T (for LQR: K^T) as CSR, built from the kept gains."""
    T = maps.horizon
    n, m = maps.n_states, maps.n_inputs
    if maps.method == "lqr":
        return sp.csr_array((gains.value, (gains.col, gains.row)), shape=(n, m)), None
    R = [sp.csr_array((n, n)) for _ in range(T + 1)]
    M = [sp.csr_array((n, m)) for _ in range(T + 1)]
    for which, store, shape in ((0, R, (n, n)), (1, M, (n, m))):
        sel = gains.matrix == which
        for k in unique(gains.k[sel]):
            s = sel & (gains.k == k)
            store[int(k)] = sp.csr_array((gains.value[s], (gains.col[s], gains.row[s])), shape=shape)
    return R, M


def _realization_error(maps: ClosedLoopMaps, kept: _Gains) -> float:
    """Largest |response - designed map| over k <= T (every impulse) after dropping gains."""
    T = maps.horizon
    R, M = _kept_rows(maps, kept)
    if maps.method == "lqr":
        blocks = realization_response(maps.plant.A, maps.plant.B, "lqr", None, None, T, K=R, transposed=True)
    else:
        blocks = realization_response(maps.plant.A, maps.plant.B, maps.method, R, M, T, transposed=True)
    want_R = [sp.csr_array(r.T) for r in maps.R]
    want_M = [sp.csr_array(x.T) for x in maps.M]
    err = 0.0
    for j0, j1, X, U in blocks:
        for k in range(T + 1):
            for got, want in ((X[k], want_R[k]), (U[k], want_M[k])):
                diff = sp.csr_array(got - want[j0:j1])
                err = max(err, float(np.abs(diff.data).max(initial=0.0)))
    return err
