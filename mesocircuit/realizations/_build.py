"""The lowering pieces every realization shares (moved from compiler/lower.py unchanged): the plant
and its sensors, the sensing-delay element, actuators and their summers, delay lines with their
links, and gain blocks reading line taps. Construction is vectorized: blocks of one kind are added as
one array, edges likewise."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesocircuit.core.arrays import unique
from mesocircuit.realizations.size import check_graph_size
from mesocircuit.core.errors import GraphError
from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, Role
from mesocircuit.realizations.base import Gains

__all__ = ["add_plant_and_sensors", "sensed", "add_actuators", "Lines", "add_lines", "add_gain_blocks", "gain_nodes",
           "add_gains_at", "read_latency", "refuse_early_reads"]


def add_plant_and_sensors(b: GraphBuilder, maps: "ClosedLoopMaps", kind: BlockKind, plant_block: bool):
    plant = maps.plant
    n = plant.n_states
    pid = b.add_block(BlockKind.PLANT, -1) if plant_block else None
    sensors = b.add_blocks(np.full(n, kind), plant.state_node, index=np.arange(n), source=np.arange(n))
    if plant_block:
        port = np.arange(n) + (n if kind == BlockKind.DIST_SENSOR else 0)
        b.connect_many(np.full(n, pid), sensors, src_port=port, intent=EdgeClass.PLANT)
    return pid, sensors


def sensed(b: GraphBuilder, maps: "ClosedLoopMaps", sensors: np.ndarray, intent, node: np.ndarray | None = None
           ) -> np.ndarray:
    """With a sensing delay s (conventions section 3) every sensor reaches its own node's controller
    through a latency-s SENSE block at the node (graph/kinds.py; its s steps count as memory). Returns
    the blocks the controller reads the sensed signals from. `node[q]`: the node of sensor q (default:
    one sensor per state, at its node; output feedback passes its measurements' sensor_node)."""
    s = maps.problem.sense_delay
    if s == 0:
        return sensors
    node = maps.plant.state_node if node is None else node
    n = node.size
    late = b.add_blocks(np.full(n, BlockKind.SENSE), node, role=Role.SENSE, value=np.full(n, float(s)),
                        source=np.arange(n))
    b.connect_many(sensors, late, intent=intent)
    return late


def add_actuators(b: GraphBuilder, maps: "ClosedLoopMaps", gains: Gains, pid, plant_block: bool):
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
class Lines:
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


def add_lines(b: GraphBuilder, maps: "ClosedLoopMaps", reader, source, lag, origin, ifp_source: np.ndarray,
              forward_lag: np.ndarray | None, lag_offset: int = 0, instantaneous: bool = False
              ) -> tuple[Lines, np.ndarray]:
    """Links and delay cells for the reads (reader node, source state, lag). `origin[j]` is the block
    producing source j's signal; `ifp_source[j]` says whether that signal depends on internal feedback
    (a delta-hat with an x-hat behind it), which makes its links communicative IFPs. `instantaneous`:
    every link has latency 0 (a static gain's links; no hop lookup). Returns the lines and the pair
    index of every read."""
    plant = maps.plant
    n = plant.n_states
    key = reader.astype(np.int64) * n + source
    pairs, pair_of_read = np.unique(key, return_inverse=True)
    pair_reader, pair_source = pairs // n, pairs % n
    src_node = plant.state_node[pair_source]
    cross = pair_reader != src_node
    hops, latency = read_latency(maps, pair_reader, src_node, instantaneous)
    max_lag = np.full(pairs.size, -1, dtype=np.int64)
    np.maximum.at(max_lag, pair_of_read, lag)
    min_lag = np.full(pairs.size, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(min_lag, pair_of_read, lag)
    refuse_early_reads(pair_reader, pair_source, src_node, min_lag, hops, latency)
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
    lines = Lines(pair_reader, pair_source, latency, link, cell_base, link_ifp)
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


def add_gain_blocks(b, maps, gains: Gains, lines: Lines, pair_of_read, lag, origin, role, dest_of_row,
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


def gain_nodes(maps, gains: Gains) -> np.ndarray:
    """The node each gain sits at: its state's (R) or its actuator's (M, K)."""
    plant = maps.plant
    return np.where(gains.matrix == 0, plant.state_node[np.minimum(gains.row, plant.n_states - 1)],
                    plant.actuator_node[np.minimum(gains.row, plant.n_inputs - 1)])


def add_gains_at(b, maps, gains: Gains, taps, tap_intent, role, dest_of_row, out_intent, lag) -> np.ndarray:
    """Gain blocks reading the given tap blocks (one per gain, with the intent of that edge) and
    feeding their row's summer; each records `lag`."""
    ids = b.add_blocks(np.full(gains.value.size, BlockKind.GAIN), gain_nodes(maps, gains), role=role,
                       value=gains.value, index=gains.row, source=gains.col, k=gains.k, lag=lag)
    b.connect_many(taps, ids, intent=tap_intent)
    b.connect_many(ids, dest_of_row[gains.row], intent=out_intent)
    return ids


def read_latency(maps, reader: np.ndarray, source_node: np.ndarray, instantaneous: bool = False) -> tuple:
    """(hops, latency) of reads by node `reader` of a signal made at `source_node` (0, 0 at the node)."""
    cross = reader != source_node
    hops = np.zeros(reader.size, dtype=np.int64)
    if np.any(cross) and not instantaneous:
        hops[cross] = maps.pair_hops(reader[cross], source_node[cross])
    latency = np.zeros_like(hops) if instantaneous else maps.comm_latency(hops)
    return hops, latency


def refuse_early_reads(reader, source, source_node, lag, hops, latency) -> None:
    early = lag < latency
    if np.any(early):
        q = int(np.flatnonzero(early)[0])
        raise GraphError(
            f"node {reader[q]} reads state {source[q]}'s signal at lag {lag[q]}, but the link "
            f"from node {source_node[q]} ({hops[q]} hops) delivers it only after {latency[q]} step(s); the maps "
            f"violate the communication-delay support; re-synthesize with the same comm_speed/act_delay")


