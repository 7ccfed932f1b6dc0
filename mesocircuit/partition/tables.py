"""A part's share of the graph IR as plain column tables (what one Parquet shard holds), cut from a
SignalGraph that contains the part (the whole graph, or a part's halo graph) by the node each block
sits at. Blocks keep the whole graph's order; an edge belongs to the part of its destination block
(an edge into the plant, to its source's); an edge whose source sits in another part is an incoming
boundary link, named by a key both sides compute, and the source's part lists it as an export."""

from __future__ import annotations

import hashlib

import numpy as np

from mesocircuit.graph.ir import BlockKind, Role, SignalGraph

__all__ = ["BLOCK_COLUMNS", "EDGE_COLUMNS", "EXTERNAL", "PLANT", "part_tables", "block_signature"]

BLOCK_COLUMNS = ("kind", "node", "role", "value", "index", "source", "k", "lag")
EDGE_COLUMNS = ("src", "src_port", "dst", "dst_port", "sign", "intent", "key", "through")
EXTERNAL = -1   # src (incoming) or dst (export) in another part: see `key`
PLANT = -2      # the plant block, which no part owns (ports as in the IR)

_ACTUATOR_INDEX = (Role.U, Role.M_GAIN, Role.K_GAIN)


def global_ids(graph: SignalGraph, node_map, state_map, actuator_map) -> dict:
    """The block columns with nodes, state and actuator indices mapped to the whole plant's numbering
    (identity maps for the whole graph)."""
    kind, role = graph.kind, graph.role
    node = np.where(graph.node >= 0, node_map[np.maximum(graph.node, 0)], -1)
    act_index = (kind == BlockKind.ACTUATOR) | np.isin(role, _ACTUATOR_INDEX)
    index = graph.index.astype(np.int64)
    index = np.where(index < 0, -1, np.where(act_index, actuator_map[np.maximum(index, 0) % max(actuator_map.size, 1)],
                                             state_map[np.maximum(index, 0) % max(state_map.size, 1)]))
    source = graph.source.astype(np.int64)
    act_source = role == Role.B_GAIN
    source = np.where(source < 0, -1, np.where(act_source, actuator_map[np.maximum(source, 0) % max(actuator_map.size, 1)],
                                               state_map[np.maximum(source, 0) % max(state_map.size, 1)]))
    return {"kind": kind.astype(np.int8), "node": node.astype(np.int64), "role": role.astype(np.int8),
            "value": graph.value.astype(np.float64), "index": index, "source": source,
            "k": graph.k.astype(np.int16), "lag": graph.lag.astype(np.int16)}


def block_signature(cols: dict, blocks: np.ndarray) -> np.ndarray:
    """Per block a byte string naming it independently of block numbering (kind, node, role, index,
    source, k, lag: unique in every realization's graph)."""
    rec = np.empty(blocks.size, dtype=[("kind", "i1"), ("node", "i8"), ("role", "i1"), ("index", "i8"),
                                        ("source", "i8"), ("k", "i2"), ("lag", "i2")])
    for name in rec.dtype.names:
        rec[name] = cols[name][blocks]
    return rec.view(np.dtype((np.void, rec.dtype.itemsize)))


def _keys(src_sig, dst_sig, src_port, dst_port) -> np.ndarray:
    out = np.empty(src_sig.size, dtype=np.int64)
    for i in range(src_sig.size):
        h = hashlib.blake2b(src_sig[i].tobytes() + dst_sig[i].tobytes()
                            + int(src_port[i]).to_bytes(4, "little", signed=True)
                            + int(dst_port[i]).to_bytes(4, "little", signed=True), digest_size=8)
        out[i] = int.from_bytes(h.digest(), "little", signed=True)
    return out


def part_tables(graph: SignalGraph, owned_node: np.ndarray, node_map=None, state_map=None, actuator_map=None,
                n_states: int | None = None):
    """(blocks, edges) tables of the part whose nodes are `owned_node` (a boolean per node of `graph`).
    `*_map`: local -> global numbering when `graph` is a halo graph (None: the whole graph), whose plant
    has `n_states` states (the plant's ports are renumbered to it)."""
    ident = (lambda n: np.arange(n, dtype=np.int64))
    node_map = ident(graph.n_nodes) if node_map is None else node_map
    state_map = ident(graph.n_states) if state_map is None else state_map
    actuator_map = ident(graph.n_inputs) if actuator_map is None else actuator_map
    cols = global_ids(graph, node_map, state_map, actuator_map)
    owned = np.where(graph.node >= 0, owned_node[np.maximum(graph.node, 0)], False)
    blocks = np.flatnonzero(owned)
    local = np.full(graph.n_blocks, EXTERNAL, dtype=np.int64)
    local[blocks] = np.arange(blocks.size)
    plant = graph.plant_block
    if plant is not None:
        local[plant] = PLANT
    src, dst = graph.src.astype(np.int64), graph.dst.astype(np.int64)
    to_plant = (dst == plant) if plant is not None else np.zeros(src.size, dtype=bool)
    mine = np.where(to_plant, owned[src], owned[dst])
    export = ~to_plant & ~owned[dst] & owned[src] & (local[dst] != PLANT)
    keep = np.flatnonzero(mine | export)
    through = graph.has_feedthrough()[dst[keep]]
    e_src, e_dst = local[src[keep]], local[dst[keep]]
    cross = (e_src == EXTERNAL) | (e_dst == EXTERNAL)
    key = np.zeros(keep.size, dtype=np.int64)
    cq = np.flatnonzero(cross)
    if cq.size:
        base = _keys(block_signature(cols, src[keep][cq]), block_signature(cols, dst[keep][cq]),
                     graph.src_port[keep][cq], graph.dst_port[keep][cq])
        # identical wires (a hand-edited graph may hold two links alike) are told apart by their rank
        # among their like in edge order, which both ends' parts see the same
        order = np.argsort(base, kind="stable")
        sb = base[order]
        first = np.r_[0, np.flatnonzero(sb[1:] != sb[:-1]) + 1]
        rank = np.arange(sb.size) - np.repeat(first, np.diff(np.r_[first, sb.size]))
        ranked = np.empty_like(rank)
        ranked[order] = rank
        key[cq] = base ^ (ranked * np.int64(0x9E3779B97F4A7C15 - (1 << 64)))
    blocks_t = {name: cols[name][blocks] for name in BLOCK_COLUMNS}
    src_port = graph.src_port[keep].astype(np.int64)
    dst_port = graph.dst_port[keep].astype(np.int64)
    n_local = graph.n_states
    n_global = n_local if n_states is None else int(n_states)
    from_plant = e_src == PLANT
    state_port = src_port % max(n_local, 1)
    src_port = np.where(from_plant, state_map[state_port] + np.where(src_port >= n_local, n_global, 0), src_port)
    dst_port = np.where(e_dst == PLANT, actuator_map[np.maximum(dst_port, 0) % max(actuator_map.size, 1)], dst_port)
    edges_t = {"src": e_src, "src_port": src_port.astype(np.int32), "dst": e_dst,
               "dst_port": dst_port.astype(np.int32), "sign": graph.sign[keep].astype(np.int8),
               "intent": graph.intent[keep].astype(np.int8), "key": key, "through": through.astype(bool)}
    return blocks_t, edges_t
