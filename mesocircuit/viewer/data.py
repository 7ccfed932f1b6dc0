"""What the HTML viewer embeds: a compact, deterministic JSON description of a compiled graph (network
layout, links with their latency and the gains they carry, per-node counts and memory, every gain)
from which the page draws the network, each node's circuit, memory patch and equations lazily.

Only the graph IR and the analysis passes are read (never R, M directly), so a graph read back from
JSON is shown the same way. Arrays are stored column-wise (one list per field) to keep 10^3-node
files a few MB; gain values are rounded to 6 significant digits (the page is for looking, the JSON
report is for numbers).
"""

from __future__ import annotations

import math

import numpy as np

from mesocircuit.analysis.classify import EdgeClassification, classify_edges
from mesocircuit.analysis.memory import MemoryReport, memory
from mesocircuit.arrays import unique
from mesocircuit.graph.ir import BlockKind, Role, SignalGraph

__all__ = ["page_data", "node_layout"]

# the gain letter and the signal each method's gains read (DESIGN.md section 4)
_LETTER = {int(Role.R_GAIN): "R", int(Role.M_GAIN): "M", int(Role.K_GAIN): "K"}
_SIGNAL = {"sls": "dhat", "mdesign": "w", "lqr": "x"}
LAYOUT_SPRING_LIMIT = 300  # above this many nodes the spectral layout (sparse eigenvectors) is used


def _sig(v: float) -> float:
    """6 significant digits, as a float that prints the same on every machine."""
    return float(f"{float(v):.6g}")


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
    carries A, else the links the controller uses."""
    state_node = facts["state_node"]
    pairs = [link_pairs.reshape(-1, 2)]
    A = facts["A"]
    if A is not None:
        import scipy.sparse as sp

        coo = sp.coo_array(A)
        pairs.append(np.stack([state_node[coo.row], state_node[coo.col]], axis=1))
    allp = np.concatenate(pairs).astype(np.int64)
    allp = allp[allp[:, 0] != allp[:, 1]]
    allp = np.sort(allp, axis=1)
    return np.unique(allp, axis=0) if allp.size else allp.reshape(0, 2)


def node_layout(n_nodes: int, edges: np.ndarray) -> np.ndarray:
    """Deterministic 2-D positions (n_nodes x 2, in [0, 1000]): a circle for a ring, Kamada-Kawai up to
    LAYOUT_SPRING_LIMIT nodes, spectral (Laplacian eigenvectors) above."""
    import networkx as nx

    g = nx.Graph()
    g.add_nodes_from(range(n_nodes))
    g.add_edges_from(map(tuple, edges.tolist()))
    degrees = np.array([d for _, d in sorted(g.degree())])
    if n_nodes <= 2:
        pos = {i: (float(i), 0.0) for i in range(n_nodes)}
    elif nx.is_connected(g) and np.all(degrees == 2):  # a ring: the circle in node order
        pos = nx.circular_layout(g)
        order = list(nx.dfs_preorder_nodes(g, 0))
        angle = 2 * math.pi * np.arange(n_nodes) / n_nodes
        pos = {v: (math.cos(a), math.sin(a)) for v, a in zip(order, angle)}
    elif n_nodes <= LAYOUT_SPRING_LIMIT and nx.is_connected(g):
        pos = nx.kamada_kawai_layout(g)
    else:
        try:
            pos = nx.spectral_layout(g)
        except Exception:  # disconnected or degenerate spectra: a circle is always readable
            pos = nx.circular_layout(g)
    xy = np.array([pos[i] for i in range(n_nodes)], dtype=float).reshape(n_nodes, 2)
    span = np.ptp(xy, axis=0)
    span[span == 0] = 1.0
    xy = (xy - xy.min(axis=0)) / span.max() * 1000.0
    return np.round(xy, 1)


def page_data(graph: SignalGraph, report: dict, title: str, classification: EdgeClassification | None = None,
              mem: MemoryReport | None = None) -> dict:
    """The two JSON objects the page embeds (see module docstring): `summary` (network, per-node facts,
    report), parsed at load, and `detail` (memory patches and gains), parsed when a node is opened.
    `report` is the CLI's report dict."""
    facts = _graph_facts(graph)
    cls = classification if classification is not None else classify_edges(graph, check=False)
    mem = mem if mem is not None else memory(graph)
    n_nodes, state_node = facts["n_nodes"], facts["state_node"]
    kind, node, source = graph.kind, graph.node.astype(np.int64), graph.source.astype(np.int64)

    gains = np.flatnonzero((kind == BlockKind.GAIN) & (graph.value != 0))
    g_node, g_src = node[gains], source[gains]
    g_letter = np.array([_LETTER.get(int(r), "G") for r in graph.role[gains]], dtype=object)
    g_abs = np.abs(graph.value[gains])

    # links: one per (reader node, source state); the network shows one edge per (source node, reader)
    links = np.flatnonzero(kind == BlockKind.LINK)
    l_reader, l_state = node[links], source[links]
    l_src = np.where(l_state >= 0, state_node[np.maximum(l_state, 0)], -1)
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
    xy = node_layout(n_nodes, _topology_edges(graph, facts, link_pairs))

    # per-node facts
    actuated = np.zeros(n_nodes, dtype=bool)
    actuated[facts["actuator_node"]] = True
    fwd = np.zeros(n_nodes, dtype=bool)
    fwd[g_node[np.isin(g_letter, ("M", "K"))]] = True
    fwd &= actuated
    pred = np.zeros(n_nodes, dtype=bool)
    pred[g_node[g_letter == "R"]] = True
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
    cbounds = np.searchsorted(cell_key[corder], np.r_[pkeys, np.iinfo(np.int64).max])
    cbounds[-1] = corder.size
    at = np.clip(np.searchsorted(rk, pkeys), 0, max(rk.size - 1, 0))
    has_read = (rk[at] == pkeys) if rk.size else np.zeros(pkeys.size, dtype=bool)
    patch_latency = np.where(has_read, mem.read_latency[first[at]] if rk.size else 0, 0)
    patch = {"node": (pkeys // ns).tolist(), "source": (pkeys % ns).tolist(),
             "latency": [int(v) for v in patch_latency],
             "held": [_ranges(mem.cell_lag[corder[cbounds[i]:cbounds[i + 1]]]) for i in range(pkeys.size)]}

    order = np.lexsort((graph.k[gains], g_src, graph.index[gains], g_letter.astype(str), g_node))
    gains_out = {
        # gains sorted by node: node v's gains are start[v] .. start[v + 1] - 1
        "start": np.searchsorted(g_node[order], np.arange(n_nodes + 1)).tolist(),
        "letter": "".join(g_letter[order].tolist()),
        "row": graph.index[gains][order].astype(int).tolist(), "source": g_src[order].tolist(),
        "k": graph.k[gains][order].astype(int).tolist(), "lag": graph.lag[gains][order].astype(int).tolist(),
        "value": [_sig(v) for v in graph.value[gains][order]],
    }
    summary = {
        "schema": "mesocircuit.viewer/1", "title": title, "method": facts["method"],
        "signal": _SIGNAL.get(facts["method"], "dhat"), "n_nodes": n_nodes, "n_states": facts["n_states"],
        "state_node": state_node.tolist(), "actuator_node": facts["actuator_node"].tolist(),
        "nodes": nodes, "links": {k: [d[k] for d in net_links] for k in
                                  ("source", "target", "latency", "ifp", "gains", "max_gain", "states")},
        "report": report,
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


def _ranges(lags: np.ndarray) -> list[list[int]]:
    """Sorted lags as [lo, hi] runs (a delay line is one run)."""
    if lags.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(lags) != 1)
    starts = np.r_[0, breaks + 1]
    ends = np.r_[breaks, lags.size - 1]
    return [[int(lags[s]), int(lags[e])] for s, e in zip(starts, ends)]
