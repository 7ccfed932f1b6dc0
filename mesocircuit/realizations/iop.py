"""The IOP output-feedback controller (synthesis/outfb/iop.py) as a circuit: K = Z^-1 Y, i.e. in the time domain

    u(t) = sum_{k=0..T} Y(k) y(t-k) - sum_{k=1..T} Z(k) u(t-k)          (Z(0) = I, since G(0) = 0)

with delay lines of the measurements y and of the controller's own actions u, and the gains of the IOP maps
Y and Z. This module owns its lowering, its maps-level response to impulses in w and in v (`iop_response`),
the read-back of Y and Z from a graph, and the polynomial form of the loop the graph implements with the real
plant (`iop_loop_polynomial`, over s = [x; u] from the kept gains; `iop_health` takes its radius).

Per sensor q at sensor_node[q]: a measurement summer y_q (role Y) fed by C gains on the x sensors, as the SLS
output-feedback graph has (the realization check injects v_q at its output). Per actuator p a summer u_p (role
U). Per actuator p' that Z reads, one cell at its node holding u_p'(t-1) (Z reads lags >= 1; u_p'(t) itself
depends on this step's y, so what a link sends is the held value, formed before the step). Per (reading node,
y_q) one delay line holding lags 1 .. the largest read (role Y_LINE), and per (reading node, u_p') one holding
lags 2 .. the largest read after that cell (role LINE), each fed by a link of latency 0 (roles Y_LINK and LINK:
the IOP takes no communication delay) when the source sits at another node. Gains: Y(k)[p, q] on y_q at lag k into u_p (role L_GAIN: Y is
section 9's L, u's response to v), Z(k)[p, p'] on u_p' at lag k into u_p (role Z_GAIN, edge sign -1).

Classes: y lines, Y gains and the actuator summers are the forward path (a y link between nodes is sensor
sharing); the u lines and the Z gains feed the controller's own actions back into it, the internal feedback of
this circuit (predictive IFP, an efference copy); a link carrying u_p' to another node is a communicative IFP.
Read-back matrices: 0 = Y (row actuator, col sensor), 1 = Z (row actuator, col actuator).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Method, Realization
from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, Role
from mesocircuit.linalg.companion import companion_radius_of
from mesocircuit.realizations.base import Gains, RealizationBase, register, register_hook
from mesocircuit.realizations.health import HealthReport
from mesocircuit.realizations.output_feedback import measurement_of_graph
from mesocircuit.realizations.patch import gains_of_parts
from mesocircuit.realizations.size import check_graph_size, check_horizon

__all__ = ["IOPRealization", "IOP_GAIN_ROLES", "iop_candidate_gains", "iop_response", "iop_loop_polynomial",
           "Y_", "Z_", "REALIZATION", "IOP_MAPS_KEYS", "iop_maps_npz", "iop_health"]

Y_, Z_ = 0, 1
IOP_GAIN_ROLES = {Role.L_GAIN: Y_, Role.Z_GAIN: Z_}


def iop_candidate_gains(maps) -> Gains:
    """Y(0..T) and Z(1..T) (Z(0) = I is the summer itself), their nonzero entries."""
    T = maps.horizon
    parts = [(Y_, k, sp.coo_array(maps.Y[k])) for k in range(0, T + 1)]
    parts += [(Z_, k, sp.coo_array(maps.Z[k])) for k in range(1, T + 1)]
    return gains_of_parts(parts)


# ------------------------------------------------------------------ the maps-level response

def iop_response(A, B, C, gains: Gains, horizon: int, steps: int, source: str = "w", chunk: int = 4096):
    """Generator of (j0, j1, X, U): the loop of plant (A, B, C) and u = Z^-1 Y y with `gains`, on unit impulses
    w(0) = e_j (source "w") or v(0) = e_q (source "v"); X[k], U[k] (k = 0..steps) CSR, one row per impulse."""
    A, B, C = (sp.csr_array(x).toarray() for x in (A, B, C))
    n, m = B.shape
    p = C.shape[0]
    T = horizon
    Y = [y.toarray() for y in gains.elements(Y_, T + 1, m, p)]
    Z = [z.toarray() for z in gains.elements(Z_, T + 1, m, m)]
    width = n if source == "w" else p
    for j0 in range(0, width, chunk):
        j1 = min(width, j0 + chunk)
        c = j1 - j0
        impulse = np.zeros((width, c))
        impulse[np.arange(j0, j1), np.arange(c)] = 1.0
        x = np.zeros((n, c))
        ys, us, X, U = [], [], [], []
        for t in range(steps + 1):
            y = C @ x + (impulse if source == "v" and t == 0 else 0.0)
            ys.append(y)
            u = np.zeros((m, c))
            for k in range(0, min(T, t) + 1):
                u += Y[k] @ ys[t - k]
            for k in range(1, min(T, t) + 1):
                u -= Z[k] @ us[t - k]
            us.append(u)
            X.append(sp.csr_array(x.T))
            U.append(sp.csr_array(u.T))
            x = A @ x + B @ u + (impulse if source == "w" and t == 0 else 0.0)
        yield j0, j1, X, U


# ------------------------------------------------------------------ lowering

def _lines(b: GraphBuilder, reader, src, src_node, lag, origin, line_role, link_role, line_intent, link_intent,
           line_source, lag_offset: int = 0):
    """One delay line per (reader node, source signal) holding lags 1 .. the largest read, fed by a link of latency
    0 when the source sits elsewhere; cells record their lag + `lag_offset` (the steps the origin already holds
    the signal back). Returns the block holding each read (reader, src, lag) and whether it is the link itself."""
    width = int(src.max(initial=-1)) + 1
    key = reader.astype(np.int64) * max(width, 1) + src
    pairs, pair_of = np.unique(key, return_inverse=True)
    p_reader, p_src = pairs // max(width, 1), pairs % max(width, 1)
    cross = p_reader != src_node[p_src]
    head = origin[p_src].copy()
    cq = np.flatnonzero(cross)
    links = b.add_blocks(np.full(cq.size, BlockKind.LINK), p_reader[cq], role=link_role, value=0.0,
                         source=line_source(p_src[cq]))
    b.connect_many(origin[p_src[cq]], links, intent=link_intent)
    head[cq] = links
    max_lag = np.zeros(pairs.size, dtype=np.int64)
    np.maximum.at(max_lag, pair_of, lag)
    total = int(max_lag.sum())
    starts = np.r_[0, np.cumsum(max_lag)[:-1]].astype(np.int64)
    cell_pair = np.repeat(np.arange(pairs.size), max_lag)
    cell_lag = 1 + (np.arange(total) - starts[cell_pair])
    cells = b.add_blocks(np.full(total, BlockKind.DELAY), p_reader[cell_pair], role=line_role,
                         source=line_source(p_src[cell_pair]), lag=cell_lag + lag_offset)
    base = np.zeros(pairs.size, dtype=np.int64)
    if total:
        base[max_lag > 0] = cells[starts[max_lag > 0]]

    def tap(pair, at):
        return np.where(at == 0, head[pair], base[pair] + at - 1)

    first = cell_lag == 1
    b.connect_many(tap(cell_pair, cell_lag - 1), cells,
                   intent=np.where(first & cross[cell_pair], link_intent, line_intent).astype(np.int8))
    return tap(pair_of, lag), (lag == 0) & cross[pair_of]


def _action_history(b: GraphBuilder, an, u_of, read) -> np.ndarray:
    """Per actuator p' that a Z gain reads, one cell at its own node holding u_p'(t-1) (role LINE, lag 1): the
    origin of every line of u_p', so that a link sends a signal formed before the step (the code generator's
    send phase: u_p'(t) itself depends on this step's y messages) and u_p' is stored once at its node."""
    first = np.full(u_of.size, -1, dtype=np.int64)
    first[read] = b.add_blocks(np.full(read.size, BlockKind.DELAY), an[read], role=Role.LINE, source=-1, lag=1)
    b.connect_many(u_of[read], first[read], intent=EdgeClass.PREDICTIVE_IFP)
    return first


def lower_iop(b: GraphBuilder, maps, gains: Gains, plant_block: bool) -> None:
    plant, meas = maps.plant, maps.measurement
    n, m, p = plant.n_states, plant.n_inputs, meas.n_sensors
    sn, an, qn = plant.state_node, plant.actuator_node, meas.sensor_node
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
    is_z = gains.matrix == Z_
    used = unique(np.r_[gains.row, gains.col[is_z]].astype(np.int64))
    usum = b.add_blocks(np.full(used.size, BlockKind.SUMMER), an[used], role=Role.U, index=used)
    acts = b.add_blocks(np.full(used.size, BlockKind.ACTUATOR), an[used], index=used)
    b.connect_many(usum, acts, intent=EdgeClass.FORWARD)
    if plant_block:
        b.connect_many(acts, np.full(used.size, pid), dst_port=used, intent=EdgeClass.PLANT)
    u_of = np.full(m, -1, dtype=np.int64)
    u_of[used] = usum
    check_graph_size(maps.problem, blocks=b.n_blocks + 3 * gains.size, edges=b.n_edges + 4 * gains.size,
                     gains=gains.size, candidates=gains.size + (b.provenance.gains_dropped or 0),
                     tol=b.provenance.tol or 0.0)
    u_first = _action_history(b, an, u_of, unique(gains.col[is_z].astype(np.int64)))
    for which, origin, src_node, line_role, link_role, line_intent, link_intent, role, gain_intent, sign, src_of, \
            held in ((Y_, ysum, qn, Role.Y_LINE, Role.Y_LINK, EdgeClass.FORWARD, EdgeClass.FORWARD, Role.L_GAIN,
                      EdgeClass.FORWARD, 1, lambda s: s, 0),
                     (Z_, u_first, an, Role.LINE, Role.LINK, EdgeClass.PREDICTIVE_IFP, EdgeClass.COMMUNICATIVE_IFP,
                      Role.Z_GAIN, EdgeClass.PREDICTIVE_IFP, -1, lambda s: np.full(s.size, -1), 1)):
        g = gains.subset(gains.matrix == which)
        lag = g.k.astype(np.int64)
        taps, via_link = _lines(b, an[g.row], g.col, src_node, lag - held, origin, line_role, link_role, line_intent,
                                link_intent, src_of, held)
        blocks = b.add_blocks(np.full(g.size, BlockKind.GAIN), an[g.row], role=role, value=g.value, index=g.row,
                              source=g.col, k=g.k, lag=lag)
        b.connect_many(taps, blocks, intent=np.where(via_link, link_intent, gain_intent).astype(np.int8))
        b.connect_many(blocks, u_of[g.row], sign=sign, intent=gain_intent)


# ------------------------------------------------------------------ health of the implemented loop

def iop_loop_polynomial(A, B, C, gains: Gains, T: int) -> list:
    """D_1 .. D_T of the executed loop s(t) + sum_j D_j s(t-j) = 0 over s = [x; u] (n + m), from
    x(t) = A x(t-1) + B u(t-1) and u(t) = sum_k Y(k) C x(t-k) - sum_k Z(k) u(t-k), u(t)'s direct read Y(0) C x(t)
    written through x(t)'s own equation: G_1 = [[A, B], [Y(0) C A + Y(1) C, Y(0) C B - Z(1)]],
    G_j = [[0, 0], [Y(j) C, -Z(j)]] (j >= 2); D_j = -G_j."""
    A, B, C = sp.csr_array(A), sp.csr_array(B), sp.csr_array(C)
    n, m = B.shape
    p = C.shape[0]
    Y = gains.elements(Y_, T + 2, m, p)
    Z = gains.elements(Z_, T + 2, m, m)
    D = []
    for j in range(1, max(T, 1) + 1):
        if j == 1:
            top = [A, B]
            ux, uu = Y[0] @ C @ A + Y[1] @ C, Y[0] @ C @ B - Z[1]
        else:
            top = [sp.csr_array((n, n)), sp.csr_array((n, m))]
            ux, uu = Y[j] @ C, -Z[j]
        G = sp.block_array([top, [sp.csr_array(ux), sp.csr_array(uu)]], format="csr")
        G.eliminate_zeros()
        D.append(sp.csr_array(-G))
    return D


# ------------------------------------------------------------------ the realization

def _price(maps, kept: Gains) -> float:
    """The compile tolerance's price: the kept gains' response against every candidate gain's (k <= T, impulses
    in w and in v), both with the real plant."""
    plant, meas, T = maps.plant, maps.measurement, maps.horizon
    full = iop_candidate_gains(maps)
    err = 0.0
    for source in ("w", "v"):
        got = iop_response(plant.A, plant.B, meas.C, kept, T, T, source)
        want = iop_response(plant.A, plant.B, meas.C, full, T, T, source)
        for (_, _, X, U), (_, _, X0, U0) in zip(got, want):
            for a, b_ in zip(X + U, X0 + U0):
                err = max(err, float(np.abs((a - b_).toarray()).max(initial=0.0)))
    return err


class IOPRealization(RealizationBase):
    """The IOP controller u = Z^-1 Y y (module docstring), registered for IOPMaps."""

    name = Realization.IOP
    method = Method.SLS
    gain_roles = IOP_GAIN_ROLES
    maps_needs = ("measurement", "X", "W", "Y", "Z", "taps")
    maps_title = "IOPMaps (from synthesize_iop)"

    def check_maps(self, maps) -> None:
        if not self.accepts(maps):
            raise InputError("the iop realization builds IOPMaps (synthesize_iop, parametrization \"iop\"), got "
                             f"{type(maps).__name__}")
        check_horizon(maps.horizon)

    def impulse_sources(self, maps, gains: Gains, horizon: int, steps: int) -> list:
        """Impulses in w (weighted sigma_w^2) and in v (sigma_v^2, when > 0) through the loop with the plant."""
        plant, meas = maps.plant, maps.measurement
        sources = [(float(meas.sigma_w) ** 2, iop_response(plant.A, plant.B, meas.C, gains, horizon, steps, "w"))]
        if meas.sigma_v > 0:
            sources.append((float(meas.sigma_v) ** 2, iop_response(plant.A, plant.B, meas.C, gains, horizon, steps,
                                                                  "v")))
        return sources

    def realization_error(self, maps, kept: Gains) -> float:
        return _price(maps, kept)

    def candidate_gains(self, maps) -> Gains:
        self.check_maps(maps)
        return iop_candidate_gains(maps)

    def lower(self, b: GraphBuilder, maps, gains: Gains, plant_block: bool) -> None:
        lower_iop(b, maps, gains, plant_block)

    def response(self, A, B, gains: Gains, horizon: int, steps: int, chunk: int = 4096, C=None, source: str = "w"):
        if C is None:
            raise InputError("the IOP response needs the measurement matrix C")
        return iop_response(A, B, C, gains, horizon, steps, source, chunk)

    def response_of(self, A, B, R, M, K, steps: int, transposed: bool = False, chunk: int = 4096):
        raise InputError("the IOP response needs Y, Z and C; use iop_response")

    def health(self, graph):
        """HealthReport of the loop the graph implements with the real plant (iop_health)."""
        return iop_health(graph)


def iop_health(graph):
    """HealthReport of the loop an IOP graph implements with the real plant (its whole transfer, not the taps
    the design saw), from the graph's kept gains and its C: the radius of `iop_loop_polynomial`'s companion."""
    T = int(graph.provenance.horizon)
    C, _ = measurement_of_graph(graph)
    plant = graph.plant
    rho = companion_radius_of(iop_loop_polynomial(plant.A, plant.B, C, REALIZATION.read_gains(graph), T))
    note = f"IOP loop over s = [x; u] with the real plant, from the graph's gains: {rho.note}"
    value = None if np.isnan(rho.value) else float(rho.value)
    stable = None if value is None else True if rho.upper < 1 - 1e-9 else False if rho.lower >= 1 - 1e-9 else None
    return HealthReport(method=Method.SLS.value, truncated=False, residual_norm=None, delta_radius=None,
                        spectral_radius=value, bounds=(float(rho.lower), float(rho.upper)), exact=rho.exact,
                        stable=stable, note=note)


REALIZATION = register(IOPRealization())


# the keys of an IOP --maps file, with what each holds (index k first; 0-based node numbers)
IOP_MAPS_KEYS = {
    "X": "(T+1, p, p): y = X v_y, X(0) = I", "W": "(T+1, p, m): y = W v_u", "Y": "(T+1, m, p): u = Y v_y",
    "Z": "(T+1, m, m): u = Z v_u, Z(0) = I", "R": "(T+1, n, n): x = R w", "M": "(T+1, m, n): u = M w",
    "N": "(T+1, n, p): x = N v", "L": "(T+1, m, p): u = L v (= Y)", "k": "(T+1,): the spectral index 0..T",
    "G": "(taps, p, m): the plant taps the design saw, G(0) = 0, G(t) = C A^(t-1) B", "C": "(p, n): y = C x + v",
    "sensor_node": "(p,): the node of each sensor", "state_node": "(n,): the node of each state",
    "actuator_node": "(m,): the node of each actuator", "sigma_w": "(): process noise", "sigma_v": "(): measurement noise",
    "h2_cost": "(): the IOP objective at the optimum",
}


def iop_maps_npz(maps, limit: int = 2 * 2**30) -> bytes:
    """The IOP maps as .npz bytes (the keys of IOP_MAPS_KEYS); refused above `limit` bytes before anything dense."""
    import io

    T, n, m = maps.horizon, maps.plant.n_states, maps.plant.n_inputs
    p = maps.measurement.n_sensors
    size = (T + 1) * (p * p + 2 * p * m + m * m + n * n + m * n + n * p + m * p) * 8
    if size > limit:
        raise InputError(f"--maps would write dense arrays of {size / 2**30:.1f} GiB; export a smaller instance, or "
                         f"use --graph-json (the kept gains) instead")

    def dense(mats):
        return np.stack([sp.csr_array(x).toarray() for x in mats])

    meas = maps.measurement
    arrays = {f: dense(getattr(maps, f)) for f in ("X", "W", "Y", "Z", "R", "M", "N", "L")}
    arrays.update(k=np.arange(T + 1), G=np.stack(maps.plant_taps()),
                  C=sp.csr_array(meas.C).toarray(), sensor_node=np.asarray(meas.sensor_node, dtype=np.int64),
                  state_node=maps.plant.state_node, actuator_node=maps.plant.actuator_node,
                  sigma_w=np.float64(meas.sigma_w), sigma_v=np.float64(meas.sigma_v), h2_cost=np.float64(maps.h2_cost))
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


register_hook(Realization.IOP, "pipeline.maps_npz", iop_maps_npz)   # --maps of its maps
