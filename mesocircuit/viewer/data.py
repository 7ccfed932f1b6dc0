"""What the HTML viewer embeds: a compact, deterministic JSON description of a compiled graph (network
layout, links with their latency and the gains they carry, per-node counts and memory, every gain)
from which the page draws the network, each node's circuit, memory patch and equations lazily.

Only the graph IR and the analysis passes are read (never R, M directly), so a graph read back from
JSON is shown the same way. An output-feedback graph (conventions section 9) is described over its signals
beta and y, with its links carrying beta (communicative IFP) apart from those carrying y (sensor sharing). Arrays are stored column-wise (one list per field) to keep 10^3-node
files a few MB; gain values are rounded to 6 significant digits (the page is for looking, the JSON
report is for numbers).
"""

from __future__ import annotations

import math
import re

import numpy as np

from mesocircuit.analysis.classify import EdgeClassification, classify_edges
from mesocircuit.analysis.memory import MemoryReport, memory
from mesocircuit.core.arrays import unique
from mesocircuit.graph.ir import Role, SignalGraph
from mesocircuit.graph.kinds import GAIN_LETTER, kind_is
from mesocircuit.graph.styles import edge_class_hex
from mesocircuit.core.methods import Realization
from mesocircuit.realizations.base import hook_for, register_hook

__all__ = ["page_data", "node_layout", "layout_kind", "first_node", "outfb_page_data", "is_output_feedback", "OUTFB_METHOD"]

# the gain letter and the signal each method's gains read (conventions section 4)
_LETTER = {int(r): letter for r, letter in GAIN_LETTER.items()}   # R, M, K; a plant model's A, B
_SIGNAL = {"sls": "dhat", "mdesign": "w", "lqr": "x"}
LAYOUT_SPRING_LIMIT = 300  # above this many nodes (or when disconnected) the linear-time layered layout is used


def _sig(v: float) -> float:
    """6 significant digits, as a float that prints the same on every machine."""
    return float(f"{float(v):.6g}")


def _sig_list(values: np.ndarray) -> list[float]:
    """_sig of every entry (plain floats, no NumPy scalars per entry: 10^6 gains in about a second)."""
    return list(map(float, map("{:.6g}".format, np.asarray(values, dtype=float).tolist())))


def _graph_facts(graph: SignalGraph) -> dict:
    """The graph metadata the viewer needs, in one place (sizes, node maps, method, plant A)."""
    plant = graph.plant
    n_states = int(graph.n_states)
    state_node = plant.state_node if plant.state_node is not None else np.arange(n_states)
    actuator_node = plant.actuator_node if plant.actuator_node is not None else np.zeros(0, dtype=np.int64)
    labels = getattr(plant, "node_labels", None)
    return dict(n_nodes=int(graph.n_nodes), n_states=n_states, n_inputs=int(graph.n_inputs),
                state_node=np.asarray(state_node, dtype=np.int64),
                actuator_node=np.asarray(actuator_node, dtype=np.int64),
                method=str(graph.method or "sls"), A=plant.A, labels=labels)


def _topology_edges(graph: SignalGraph, facts: dict, link_pairs: np.ndarray) -> np.ndarray:
    """Undirected node pairs (u < v) to lay out: the plant's coupling (A between nodes) when the graph
    carries A, else the links the controller uses. (Adding the controller's d-hop links to a plant ring
    would hide the ring and cost a general layout.)"""
    state_node = facts["state_node"]
    A = facts["A"]
    if A is not None:
        import scipy.sparse as sp

        coo = sp.coo_array(A)
        allp = np.stack([state_node[coo.row], state_node[coo.col]], axis=1)
    else:
        allp = link_pairs.reshape(-1, 2)
    allp = allp.astype(np.int64)
    allp = allp[allp[:, 0] != allp[:, 1]]
    allp = np.sort(allp, axis=1)
    return np.unique(allp, axis=0) if allp.size else allp.reshape(0, 2)


_GRID_NAME = re.compile(r"^(grid|torus)(\d{1,7})x(\d{1,7})(?:-|$)")


def grid_shape(name: str | None, n_nodes: int, edges: np.ndarray) -> tuple[int, int] | None:
    """(rows, cols) when the plant's name says it is a grid or torus (`grid3x4`, `torus8x8`, as the
    plant builders name them, node r*cols + c) and every edge joins grid neighbours; else None."""
    m = _GRID_NAME.match(str(name or ""))
    if not m:
        return None
    rows, cols = int(m.group(2)), int(m.group(3))
    if rows * cols != n_nodes or n_nodes < 2:
        return None
    r, c = np.divmod(edges.reshape(-1, 2), cols)
    dr, dc = np.abs(r[:, 0] - r[:, 1]), np.abs(c[:, 0] - c[:, 1])
    if m.group(1) == "torus":
        dr, dc = np.minimum(dr, rows - dr), np.minimum(dc, cols - dc)
    return (rows, cols) if bool(np.all(dr + dc == 1)) else None


def node_layout(n_nodes: int, edges: np.ndarray, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Deterministic 2-D positions (n_nodes x 2, in [0, 1000]): the grid itself when `shape` (rows, cols)
    is given, a line for a path (a chain; the page draws its links as arcs), a circle for a ring, Kamada-Kawai
    up to LAYOUT_SPRING_LIMIT nodes, and above that a breadth-first layered layout (O(E + n log n): a
    10^5-node network is laid out in well under a second)."""
    import scipy.sparse as sp
    from scipy.sparse import csgraph

    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if shape is not None:
        rows, cols = shape
        r, c = np.divmod(np.arange(n_nodes), cols)
        return _normalized(np.stack([c, rows - 1 - r], axis=1).astype(float))
    if n_nodes <= 2:
        return _normalized(np.stack([np.arange(n_nodes), np.zeros(n_nodes)], axis=1).astype(float))
    adj = sp.csr_array((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]])),
                       shape=(n_nodes, n_nodes))
    adj.sum_duplicates()
    degrees = np.diff(adj.indptr)
    n_comp, comp = csgraph.connected_components(adj, directed=False)
    if n_comp == 1 and len(edges) == n_nodes - 1 and degrees.max() <= 2:   # a path: a line, end to end
        end = int(np.flatnonzero(degrees == 1)[0])
        order = csgraph.breadth_first_order(adj, end, directed=False, return_predecessors=False)
        x = np.empty(n_nodes)
        x[order] = np.arange(n_nodes)
        return _normalized(np.stack([x, np.zeros(n_nodes)], axis=1))
    if n_comp == 1 and np.all(degrees == 2):  # a ring: the circle in the ring's order from node 0
        order = csgraph.depth_first_order(adj, 0, directed=False, return_predecessors=False)
        angle = np.empty(n_nodes)
        angle[order] = 2 * math.pi * np.arange(n_nodes) / n_nodes
        return _normalized(np.stack([np.cos(angle), np.sin(angle)], axis=1))
    if n_nodes <= LAYOUT_SPRING_LIMIT and n_comp == 1:
        import networkx as nx

        g = nx.Graph()
        g.add_nodes_from(range(n_nodes))
        g.add_edges_from(map(tuple, edges.tolist()))
        pos = nx.kamada_kawai_layout(g)
        return _normalized(np.array([pos[i] for i in range(n_nodes)], dtype=float).reshape(n_nodes, 2))
    return _normalized(_layered_layout(adj, n_comp, comp))


def layout_kind(n_nodes: int, edges: np.ndarray, shape: tuple[int, int] | None = None) -> str:
    """Which drawing node_layout chose for this topology: "grid", "path", "ring", "force" or "layered"."""
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if shape is not None:
        return "grid"
    if n_nodes <= 2:
        return "path"
    degrees = np.bincount(edges.ravel(), minlength=n_nodes)
    import scipy.sparse as sp
    from scipy.sparse import csgraph

    adj = sp.coo_array((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_nodes, n_nodes))
    n_comp = csgraph.connected_components(adj, directed=False)[0]
    if n_comp == 1 and len(edges) == n_nodes - 1 and degrees.max() <= 2:
        return "path"
    if n_comp == 1 and np.all(degrees == 2):
        return "ring"
    return "force" if n_nodes <= LAYOUT_SPRING_LIMIT and n_comp == 1 else "layered"


def first_node(actuated: np.ndarray, sources: np.ndarray, targets: np.ndarray, n_nodes: int) -> int:
    """The node the page opens on: the most connected actuated node (links in and out), lowest index on
    ties; the most connected node when none is actuated."""
    degree = np.bincount(np.r_[sources, targets].astype(np.int64), minlength=n_nodes)[:n_nodes]
    pool = np.flatnonzero(actuated) if np.any(actuated) else np.arange(n_nodes)
    return int(pool[np.argmax(degree[pool])]) if pool.size else 0


def _normalized(xy: np.ndarray) -> np.ndarray:
    n = xy.shape[0]
    xy = np.asarray(xy, dtype=float).reshape(n, 2)
    if n == 0:
        return xy
    span = np.ptp(xy, axis=0)
    span[span == 0] = 1.0
    xy = (xy - xy.min(axis=0)) / span.max() * 1000.0
    return np.round(xy, 1)


def _bfs_from_roots(adj, roots: np.ndarray):
    """One breadth-first search from every root at once (a virtual root joined to each): the visiting
    order and each node's level (hops from its component's root)."""
    import scipy.sparse as sp
    from scipy.sparse import csgraph

    n = adj.shape[0]
    coo = adj.tocoo()
    hub = np.full(roots.size, n)
    aug = sp.csr_array((np.ones(coo.row.size + 2 * roots.size),
                        (np.r_[coo.row, hub, roots], np.r_[coo.col, roots, hub])), shape=(n + 1, n + 1))
    order = csgraph.breadth_first_order(aug, n, directed=False, return_predecessors=False)[1:]
    level = csgraph.dijkstra(aug, directed=False, indices=n, unweighted=True)[:n] - 1.0
    return order, level.astype(np.int64)


def _layered_layout(adj, n_comp: int, comp: np.ndarray) -> np.ndarray:
    """Each connected component as breadth-first layers from a far-out node (x = hops, y = place in the
    layer, in the order the search reached it, so neighbours sit near each other); components on shelves.
    Two breadth-first searches and a few sorts: O(E + n log n)."""
    n = adj.shape[0]
    roots = np.unique(comp, return_index=True)[1]  # the lowest node of each component
    _, level = _bfs_from_roots(adj, roots)
    # a pseudo-peripheral root per component (the deepest node of the first search, lowest index on ties)
    far = np.lexsort((np.arange(n), -level, comp))
    first_of = np.searchsorted(comp[far], np.arange(n_comp))
    order, level = _bfs_from_roots(adj, far[first_of])
    rank_in_order = np.empty(n, dtype=np.int64)
    rank_in_order[order] = np.arange(n)
    by = np.lexsort((rank_in_order, level, comp))
    key = comp[by] * (n + 1) + level[by]
    group_start = np.r_[0, np.flatnonzero(np.diff(key)) + 1]
    sizes = np.diff(np.r_[group_start, n])
    within = np.arange(n) - np.repeat(group_start, sizes)
    y = np.empty(n, dtype=float)
    # centre each layer on its component's axis
    y[by] = within - (np.repeat(sizes, sizes) - 1) / 2.0
    x = level.astype(float)
    # component boxes: depth (max level + 1) by height (widest layer), packed on shelves ~sqrt(area) wide
    depth = np.zeros(n_comp)
    np.maximum.at(depth, comp, x + 1)
    height = np.zeros(n_comp)
    np.maximum.at(height, comp[by][group_start], sizes.astype(float))
    width = depth + 1.0
    shelf_width = max(float(np.sqrt(np.sum(width * (height + 1.0)))), float(width.max()))
    x_start = np.r_[0.0, np.cumsum(width)[:-1]]
    shelf = np.floor(x_start / shelf_width).astype(np.int64)
    shelf_first = np.searchsorted(shelf, shelf)
    x_off = x_start - x_start[shelf_first]
    n_shelf = int(shelf.max()) + 1
    shelf_h = np.zeros(n_shelf)
    np.maximum.at(shelf_h, shelf, height + 1.0)
    y_shelf = np.r_[0.0, np.cumsum(shelf_h)[:-1]]
    y_off = y_shelf[shelf] + (height + 1.0) / 2.0
    return np.stack([x + x_off[comp], -(y + y_off[comp])], axis=1)


def page_data(graph: SignalGraph, report: dict, title: str, classification: EdgeClassification | None = None,
              mem: MemoryReport | None = None) -> dict:
    """The two JSON objects the page embeds (see module docstring): `summary` (network, per-node facts,
    report), parsed at load, and `detail` (memory patches and gains), parsed when a node is opened.
    `report` is the CLI's report dict. A realization drawn its own way answers through its registered
    "viewer.page_data" hook (output feedback: outfb_page_data, its own classes; then `classification` and `mem`
    are classify_outfb / outfb_memory of the graph, or None)."""
    own = hook_for(graph, "viewer.page_data")
    if own is not None:
        return own(graph, report, title, classification, mem)
    facts = _graph_facts(graph)
    cls = classification if classification is not None else classify_edges(graph, check=False)
    mem = mem if mem is not None else memory(graph)
    n_nodes, state_node = facts["n_nodes"], facts["state_node"]
    kind, node, source = graph.kind, graph.node.astype(np.int64), graph.source.astype(np.int64)

    gains = np.flatnonzero(kind_is(kind, "value", "gain") & (graph.value != 0))
    g_node, g_src = node[gains], source[gains]
    g_letter = np.array([_LETTER.get(int(r), "G") for r in graph.role[gains]], dtype=object)
    g_abs = np.abs(graph.value[gains])

    # links: one per (reader node, source state); the network shows one edge per (source node, reader)
    links = np.flatnonzero(kind_is(kind, "storage", "link"))
    l_reader, l_state = node[links], source[links]
    l_src = np.where(l_state >= 0, state_node[np.maximum(l_state, 0)], -1)
    if mem.link_from is not None:   # where each link's signal is made (a plant model's u_p: source -1)
        made = np.full(graph.n_blocks, -1, dtype=np.int64)
        made[mem.link_block] = mem.link_from
        l_src = np.where(made[links] >= 0, made[links], l_src)
    # network links join two nodes; a latency-s sensing element (a link inside one node) is memory
    cross = (l_src >= 0) & (l_src != l_reader)
    links, l_reader, l_state, l_src = links[cross], l_reader[cross], l_state[cross], l_src[cross]
    l_lat = graph.value[links].astype(np.int64)
    l_ifp = cls.ifp_links[links]
    nn = max(n_nodes, 1)
    keys, inverse = np.unique(l_src * nn + l_reader, return_inverse=True)
    latency = np.full(keys.size, np.iinfo(np.int64).max)
    np.minimum.at(latency, inverse, l_lat)
    ifp = np.zeros(keys.size, dtype=bool)
    np.logical_or.at(ifp, inverse, l_ifp)
    # gains carried: gains at the reader whose source state lives at the link's source node
    g_pair = np.where(g_src >= 0, state_node[np.maximum(g_src, 0)] * nn + g_node, -1)
    at = np.clip(np.searchsorted(keys, g_pair), 0, max(keys.size - 1, 0))
    carried = (keys.size > 0) & (keys[at] == g_pair) if keys.size else np.zeros(g_pair.size, dtype=bool)
    n_carried = np.bincount(at[carried], minlength=keys.size)
    max_carried = np.zeros(keys.size)
    np.maximum.at(max_carried, at[carried], g_abs[carried])
    order = np.lexsort((l_state, inverse))
    bounds = np.searchsorted(inverse[order], np.arange(keys.size + 1))
    net_links = [{
        "source": int(key // nn), "target": int(key % nn), "latency": int(latency[i]), "ifp": bool(ifp[i]),
        "states": sorted({int(s) for s in l_state[order[bounds[i]:bounds[i + 1]]]}),
        "gains": int(n_carried[i]), "max_gain": _sig(max_carried[i]),
    } for i, key in enumerate(keys)]
    link_pairs = np.array([[d["source"], d["target"]] for d in net_links], dtype=np.int64).reshape(-1, 2)
    topo_edges = _topology_edges(graph, facts, link_pairs)
    plant_name = (report.get("plant") or {}).get("name") if isinstance(report, dict) else None
    shape = grid_shape(plant_name, n_nodes, topo_edges)
    xy = node_layout(n_nodes, topo_edges, shape=shape)

    # per-node facts
    actuated = np.zeros(n_nodes, dtype=bool)
    actuated[facts["actuator_node"]] = True
    fwd = np.zeros(n_nodes, dtype=bool)
    fwd[g_node[np.isin(g_letter, ("M", "K"))]] = True
    fwd &= actuated
    pred = np.zeros(n_nodes, dtype=bool)
    pred[g_node[np.isin(g_letter, ("R", "A", "B"))]] = True   # R gains, or a plant model's A x + B u
    comm_in = np.zeros(n_nodes, dtype=np.int64)
    share_in = np.zeros(n_nodes, dtype=np.int64)
    for d in net_links:
        if d["gains"]:
            (comm_in if d["ifp"] else share_in)[d["target"]] += 1
    labels = facts["labels"]
    nodes = {
        "x": xy[:, 0].tolist(), "y": xy[:, 1].tolist(),
        "label": [str(labels[i]) if labels is not None else str(i) for i in range(n_nodes)],
        "actuated": actuated.astype(int).tolist(), "forward": fwd.astype(int).tolist(),
        "predictive": pred.astype(int).tolist(), "communicative_in": comm_in.tolist(),
        "sharing_in": share_in.tolist(), "cells": [int(v) for v in mem.cells_per_node],
        "states": _group(state_node, n_nodes), "actuators": _group(facts["actuator_node"], n_nodes),
    }

    # memory patch runs: per (node, source state) the lags held in delay cells at the node
    ns = max(facts["n_states"], 1)
    cell_key = mem.cell_node.astype(np.int64) * ns + mem.cell_source
    read_key = mem.read_node.astype(np.int64) * ns + mem.read_source
    rk, first = np.unique(read_key, return_index=True)
    pkeys = unique(np.concatenate([cell_key, rk]))
    corder = np.lexsort((mem.cell_lag, cell_key))
    at = np.clip(np.searchsorted(rk, pkeys), 0, max(rk.size - 1, 0))
    has_read = (rk[at] == pkeys) if rk.size else np.zeros(pkeys.size, dtype=bool)
    patch_latency = np.where(has_read, mem.read_latency[first[at]] if rk.size else 0, 0)
    patch = {"node": (pkeys // ns).tolist(), "source": (pkeys % ns).tolist(),
             "latency": [int(v) for v in patch_latency],
             "held": _runs_per_patch(cell_key[corder], mem.cell_lag[corder], pkeys)}

    gains_out = _gains_table(graph, gains, g_node, g_letter, g_src, n_nodes)
    summary = {
        "schema": "mesocircuit.viewer/1", "title": title, "method": facts["method"],
        "signal": _SIGNAL.get(facts["method"], "dhat"), "n_nodes": n_nodes, "n_states": facts["n_states"],
        "state_node": state_node.tolist(), "actuator_node": facts["actuator_node"].tolist(),
        "nodes": nodes, "links": {k: [d[k] for d in net_links] for k in
                                  ("source", "target", "latency", "ifp", "gains", "max_gain", "states")},
        "layout": layout_kind(n_nodes, topo_edges, shape),
        "first_node": first_node(actuated, link_pairs[:, 0], link_pairs[:, 1], n_nodes),
        "report": report,
        "edge_colors": edge_class_hex(),   # the DOT export's and the figures' colours (graph/styles.py)
    }
    # the per-node detail is parsed by the page only when a node is first opened
    return {"summary": summary, "detail": {"patch": patch, "gains": gains_out}}


def _group(owner: np.ndarray, n_nodes: int) -> list[list[int]]:
    """For each node the indices (states or actuators) it owns."""
    out: list[list[int]] = [[] for _ in range(n_nodes)]
    for idx, v in enumerate(owner.tolist()):
        if 0 <= v < n_nodes:
            out[v].append(idx)
    return out


def _runs_per_patch(keys: np.ndarray, lags: np.ndarray, patch_keys: np.ndarray) -> list[list[list[int]]]:
    """Per patch key (sorted), its lags as [lo, hi] runs (a delay line is one run); `keys`, `lags` are
    the cells sorted by (key, lag). Vectorized over all cells: one list slice per patch."""
    if lags.size == 0:
        return [[] for _ in range(patch_keys.size)]
    lags = lags.astype(np.int64)
    breaks = np.flatnonzero((np.diff(keys) != 0) | (np.diff(lags) != 1))
    starts, ends = np.r_[0, breaks + 1], np.r_[breaks, lags.size - 1]
    runs = np.stack([lags[starts], lags[ends]], axis=1).tolist()
    first = np.searchsorted(np.searchsorted(patch_keys, keys[starts]), np.arange(patch_keys.size + 1))
    return [runs[first[i]:first[i + 1]] for i in range(patch_keys.size)]


# ------------------------------------------------------------------ output feedback (conventions section 9)

OUTFB_METHOD = "sls-output-feedback"   # the viewer's (and the outfb report's) name of the method


def is_output_feedback(graph: SignalGraph) -> bool:
    """Does the graph realize an output-feedback controller (realizations/output_feedback.py)?"""
    from mesocircuit.core.methods import Realization

    return graph.provenance.realization == Realization.OUTPUT_FEEDBACK.value


def outfb_page_data(graph: SignalGraph, report: dict, title: str, classes=None, mem=None) -> dict:
    """page_data of an output-feedback graph, in the same schema, over the controller's signals: signal s
    is beta_s for s < n_states and y_(s - n_states), measurement s - n_states, otherwise (summary
    `n_sensors`, `sensor_node`; `signal` "beta"). Links are keyed by (source node, reader, what they carry),
    so a pair of nodes sharing both beta (communicative IFP, `ifp` true) and y (sensor sharing, `sharing`
    true) shows two links; `states` lists the signals a link carries. Gains are R, M, N, L (C is the plant's
    measurement, not the controller's); `classes`, `mem`: classify_outfb / outfb_memory of this graph."""
    from mesocircuit.analysis.outfb import classify_outfb, outfb_memory
    from mesocircuit.graph.ir import BlockKind
    from mesocircuit.realizations.output_feedback import measurement_of_graph

    facts = _graph_facts(graph)
    mem = outfb_memory(graph) if mem is None else mem
    cls = classify_outfb(graph) if classes is None else classes
    n_nodes, n = facts["n_nodes"], facts["n_states"]
    _, sensor_node = measurement_of_graph(graph)
    signal_node = np.concatenate([facts["state_node"], sensor_node]).astype(np.int64)
    kind, role, node = graph.kind, graph.role, graph.node.astype(np.int64)
    reads_y = np.isin(role, (Role.N_GAIN, Role.L_GAIN, Role.Y_LINE, Role.Y_LINK))
    # the signal a block carries: beta_j -> j, y_q -> n + q
    signal = graph.source.astype(np.int64) + np.where(reads_y, n, 0)

    gains = np.flatnonzero((kind == BlockKind.GAIN) & np.isin(role, (Role.R_GAIN, Role.M_GAIN, Role.N_GAIN,
                                                                     Role.L_GAIN)) & (graph.value != 0))
    g_node, g_sig = node[gains], signal[gains]
    g_letter = np.array([_LETTER[int(r)] for r in role[gains]], dtype=object)
    g_abs = np.abs(graph.value[gains])
    g_y = reads_y[gains].astype(np.int64)

    nn = max(n_nodes, 1)
    # links between nodes (a sensing element, role SENSE, is a link inside its node: memory, not a network link)
    links = np.flatnonzero((kind == BlockKind.LINK) & np.isin(role, (Role.LINK, Role.Y_LINK)))
    l_reader, l_sig, l_y = node[links], signal[links], reads_y[links].astype(np.int64)
    l_src = signal_node[l_sig]
    keys, inverse = np.unique((l_src * nn + l_reader) * 2 + l_y, return_inverse=True)
    latency = np.full(keys.size, np.iinfo(np.int64).max)
    np.minimum.at(latency, inverse, graph.value[links].astype(np.int64))
    g_key = (signal_node[g_sig] * nn + g_node) * 2 + g_y
    at = np.clip(np.searchsorted(keys, g_key), 0, max(keys.size - 1, 0))
    carried = (keys[at] == g_key) if keys.size else np.zeros(g_key.size, dtype=bool)
    n_carried = np.bincount(at[carried], minlength=keys.size)
    max_carried = np.zeros(keys.size)
    np.maximum.at(max_carried, at[carried], g_abs[carried])
    order = np.lexsort((l_sig, inverse))
    bounds = np.searchsorted(inverse[order], np.arange(keys.size + 1))
    pair, sharing = keys // 2, (keys % 2).astype(bool)
    net_links = {
        "source": (pair // nn).tolist(), "target": (pair % nn).tolist(), "latency": latency.tolist(),
        "ifp": (~sharing).tolist(), "sharing": sharing.tolist(), "gains": n_carried.tolist(),
        "max_gain": _sig_list(max_carried),
        "states": [sorted(set(l_sig[order[bounds[i]:bounds[i + 1]]].tolist())) for i in range(keys.size)],
    }
    link_pairs = np.stack([pair // nn, pair % nn], axis=1) if keys.size else np.zeros((0, 2), dtype=np.int64)
    topo_edges = _topology_edges(graph, facts, link_pairs)
    plant_name = (report.get("plant") or {}).get("name") if isinstance(report, dict) else None
    shape = grid_shape(plant_name, n_nodes, topo_edges)
    xy = node_layout(n_nodes, topo_edges, shape=shape)

    actuated = np.zeros(n_nodes, dtype=bool)
    actuated[facts["actuator_node"]] = True
    fwd = np.zeros(n_nodes, dtype=bool)
    fwd[g_node[np.isin(g_letter, ("M", "L"))]] = True
    pred = np.zeros(n_nodes, dtype=bool)
    pred[g_node[g_letter == "R"]] = True
    used = n_carried > 0
    comm_in = np.bincount((pair % nn)[used & ~sharing], minlength=n_nodes)
    share_in = np.bincount((pair % nn)[used & sharing], minlength=n_nodes)
    labels = facts["labels"]
    nodes = {
        "x": xy[:, 0].tolist(), "y": xy[:, 1].tolist(),
        "label": [str(labels[i]) if labels is not None else str(i) for i in range(n_nodes)],
        "actuated": actuated.astype(int).tolist(), "forward": (fwd & actuated).astype(int).tolist(),
        "predictive": pred.astype(int).tolist(), "communicative_in": comm_in.tolist(),
        "sharing_in": share_in.tolist(), "cells": (mem.cells_beta + mem.cells_y).astype(int).tolist(),
        "states": _group(facts["state_node"], n_nodes), "actuators": _group(facts["actuator_node"], n_nodes),
        "sensors": _group(sensor_node, n_nodes),
    }

    # memory patch runs per (node, signal): the lags its delay cells hold; latency: the link's, 0 at home
    ns = max(signal_node.size, 1)
    cells = np.flatnonzero((kind == BlockKind.DELAY) & np.isin(role, (Role.LINE, Role.Y_LINE)))
    cell_key = node[cells] * ns + signal[cells]
    cell_lag = graph.lag[cells].astype(np.int64)
    pkeys = unique(np.concatenate([cell_key, g_node * ns + g_sig]))
    link_key = l_reader * ns + l_sig
    lk, first = np.unique(link_key, return_index=True)
    at = np.clip(np.searchsorted(lk, pkeys), 0, max(lk.size - 1, 0))
    via_link = (lk[at] == pkeys) if lk.size else np.zeros(pkeys.size, dtype=bool)
    patch_latency = np.where(via_link, graph.value[links][first[at]] if lk.size else 0, 0).astype(np.int64)
    # lags on y count from y_q itself: a measurement arrives s (the sensing delay) later than its link says
    patch_latency += np.where(pkeys % ns >= n, int(graph.provenance.sense_delay or 0), 0)
    corder = np.lexsort((cell_lag, cell_key))
    patch = {"node": (pkeys // ns).tolist(), "source": (pkeys % ns).tolist(), "latency": patch_latency.tolist(),
             "held": _runs_per_patch(cell_key[corder], cell_lag[corder], pkeys)}

    gains_out = _gains_table(graph, gains, g_node, g_letter, g_sig, n_nodes)
    summary = {
        "schema": "mesocircuit.viewer/1", "title": title, "method": OUTFB_METHOD, "signal": "beta",
        "n_nodes": n_nodes, "n_states": n, "n_sensors": int(sensor_node.size),
        "state_node": facts["state_node"].tolist(), "actuator_node": facts["actuator_node"].tolist(),
        "sensor_node": sensor_node.tolist(), "nodes": nodes, "links": net_links,
        "layout": layout_kind(n_nodes, topo_edges, shape),
        "first_node": first_node(actuated, link_pairs[:, 0], link_pairs[:, 1], n_nodes),
        "edge_classes": _outfb_edge_classes(graph, cls), "report": report,
        "edge_colors": edge_class_hex(),   # the DOT export's and the figures' colours (graph/styles.py)
    }
    return {"summary": summary, "detail": {"patch": patch, "gains": gains_out}}


def _outfb_edge_classes(graph: SignalGraph, cls) -> dict:
    """Edges per class derived from the wiring, with the edges into and out of y links (sensor sharing, on
    the forward path by classification) counted apart as `sensor_sharing`."""
    from mesocircuit.graph.ir import BlockKind, EdgeClass

    y_link = (graph.kind == BlockKind.LINK) & (graph.role == Role.Y_LINK)
    sharing = y_link[graph.src] | y_link[graph.dst]
    out = {c.name.lower(): int(np.count_nonzero((cls.derived == c) & ~sharing)) for c in EdgeClass}
    out["sensor_sharing"] = int(np.count_nonzero(sharing))
    return out


def _gains_table(graph, gains, g_node, g_letter, g_src, n_nodes: int) -> dict:
    """The page's gain table, sorted by node (node v's gains are start[v] .. start[v + 1] - 1), then
    letter, row, source signal and k; `g_*` give each gain's node, map letter and source signal. Rows and
    sources are written as differences from the entry before (`row_step`, `source_step`: mostly 0 in
    that order) and the lag, when it is k minus one constant for every gain, as that constant
    (`lag_is_k_minus`; else `lag`): at 10^4 nodes this is 11 MB less page than whole indices."""
    order = np.lexsort((graph.k[gains], g_src, graph.index[gains], g_letter.astype(str), g_node))
    row = graph.index[gains][order].astype(np.int64)
    source = np.asarray(g_src, dtype=np.int64)[order]
    k = graph.k[gains][order].astype(np.int64)
    lag = graph.lag[gains][order].astype(np.int64)
    out = {
        "start": np.searchsorted(g_node[order], np.arange(n_nodes + 1)).tolist(),
        "letter": "".join(g_letter[order].tolist()),
        "row_step": np.diff(row, prepend=0).tolist(), "source_step": np.diff(source, prepend=0).tolist(),
        "k": k.tolist(), "value": _sig_list(graph.value[gains][order]),
    }
    shift = k - lag
    if shift.size and np.all(shift == shift[0]):
        out["lag_is_k_minus"] = int(shift[0])
    else:
        out["lag"] = lag.tolist()
    return out


register_hook(Realization.OUTPUT_FEEDBACK, "viewer.page_data", outfb_page_data)
