"""The DOT drawing of a SignalGraph's network (to_dot without `node`, graph/export_dot.py): one box per node with
its gains, delay cells and links, one edge per (source node, reader node) pair coloured by its most internal
class; a ring on a circle and a grid as its rows at fixed positions, any other network laid out by dot."""

from __future__ import annotations

import graphviz
import numpy as np

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.graph.dot_blocks import (CLASS_TEXT, CLASS_PRIORITY, CONTROLLER_FILL, new_digraph, drawing_title, edge_attrs, add_legend, node_name)
from mesocircuit.graph.ir import EdgeClass, Role, SignalGraph
from mesocircuit.graph.kinds import Part, Storage, ValueKind, kind_is

__all__ = ["network_view", "MAX_NETWORK_NODES", "MAX_LABELLED_LINKS"]

# a full network drawing beyond this many nodes is unreadable and slow for dot to lay out
MAX_NETWORK_NODES = 200
# a network view labels each link with its latency up to this many links (beyond, labels hide the drawing)
MAX_LABELLED_LINKS = 64


def network_view(graph: SignalGraph, classes: np.ndarray) -> graphviz.Digraph:
    """The network view (to_dot without `node`; `classes`: one EdgeClass per edge): one box per node, one edge
    per (source, reader) pair; InputError above MAX_NETWORK_NODES nodes."""
    n_nodes = graph.n_nodes
    if n_nodes > MAX_NETWORK_NODES:
        raise InputError(
            f"the graph has {n_nodes} network nodes; a full network drawing is refused above "
            f"{MAX_NETWORK_NODES} (unreadable, and slow for Graphviz to lay out). Draw one node's "
            f"mesocircuit instead with --node I (to_dot(graph, node=I)), I in 0..{n_nodes - 1}")
    kind, role, block_node = graph.kind, graph.role, graph.node.astype(np.int64)
    on_node = block_node >= 0

    def per_node(mask) -> np.ndarray:
        sel = mask & on_node
        return np.bincount(block_node[sel], minlength=n_nodes)[:n_nodes]

    is_gain = kind_is(kind, "value", ValueKind.GAIN)
    gains = {letter: per_node(is_gain & (role == r))
             for letter, r in (("R", Role.R_GAIN), ("M", Role.M_GAIN), ("K", Role.K_GAIN))}
    other_gains = per_node(is_gain & ~np.isin(role, [Role.R_GAIN, Role.M_GAIN, Role.K_GAIN]))
    cells = per_node(kind_is(kind, "storage", Storage.CELL))
    links_in = per_node(kind_is(kind, "joins_nodes", True))
    state_node = graph.plant.state_node
    multi_state = state_node is not None and unique(state_node).size < state_node.size
    acts = np.flatnonzero(kind_is(kind, "part", Part.ACTUATOR))
    actuators: dict[int, list[int]] = {}
    for b in acts[np.lexsort((graph.index[acts], block_node[acts]))]:
        actuators.setdefault(int(block_node[b]), []).append(int(graph.index[b]))
    dot = new_digraph("network", drawing_title(graph, "mesocircuit network", [f"{n_nodes} nodes"]))
    links = _node_links(graph, classes)
    xy = _network_positions(graph, np.array(list(links), dtype=np.int64).reshape(-1, 2))
    if xy is not None:   # fixed positions (a ring's circle, a grid's rows): neato only draws the edges
        dot.attr("graph", layout="neato", splines="true", overlap="true")
    for i in range(n_nodes):
        acted = f"actuated: {', '.join(f'u{p}' for p in actuators[i])}" if i in actuators else "unactuated"
        gain_text = ", ".join(f"{int(c[i])} {letter}" for letter, c in gains.items() if c[i])
        if other_gains[i]:
            gain_text = ", ".join(filter(None, [gain_text, f"{int(other_gains[i])} other"]))
        rows = [acted, f"gains: {gain_text or '0'}", f"delay cells: {int(cells[i])}", f"links in: {int(links_in[i])}"]
        if multi_state:  # the node's cluster names every state it holds
            rows.insert(0, "states: " + ", ".join(f"x{j}" for j in np.flatnonzero(state_node == i)))
        summary = "\\n".join(rows)
        tooltip = f"node {i}: {summary.replace(chr(92) + 'n', '; ')}"
        with dot.subgraph(name=f"cluster_node_{i}") as cluster:
            if xy is None:
                cluster.attr(label=f"node {node_name(graph, i)}", style="rounded,filled", fillcolor=CONTROLLER_FILL,
                             color="darkgreen", id=f"cluster_node_{i}")
                cluster.node(f"node{i}", label=summary, shape="box", style="filled", fillcolor="white",
                             id=f"node{i}", tooltip=tooltip)
            else:   # neato draws a cluster as its one node's box: the node's own box is the green one
                cluster.attr(style="invis", id=f"cluster_node_{i}")
                cluster.node(f"node{i}", label=f"node {node_name(graph, i)}\\n{summary}", shape="box",
                             style="rounded,filled", fillcolor=CONTROLLER_FILL, color="darkgreen", id=f"node{i}",
                             tooltip=tooltip, pos=f"{xy[i, 0]:.3f},{xy[i, 1]:.3f}!")
    labelled = len(links) <= MAX_LABELLED_LINKS
    for (j, i), (cls, latencies, count) in links.items():
        attrs = edge_attrs(int(cls))
        lat = ",".join(str(v) for v in latencies)
        if labelled:
            attrs["label"] = f"λ={lat}" + (f" ×{count}" if count > 1 else "")
        attrs["tooltip"] = (f"node {j} → node {i}: {count} link(s) (one per state of node {j} read), "
                            f"{CLASS_TEXT[cls]}, latency {lat}")
        attrs["id"] = f"link_{j}_{i}"
        dot.edge(f"node{j}", f"node{i}", **attrs)
    notes = ["node, state (x), actuator (u) indices are 0-based",
             "one edge per (source node, reader node) pair;",
             "  λ=L: the link's latency is L steps;" if labelled else
             f"  its latency is in its tooltip (more than {MAX_LABELLED_LINKS} links: no edge labels);",
             "  ×k: the link carries k signals (k of the source node's states)",
             "gains: R (predictive), M (forward), K (static) blocks at the node"]
    present = sorted({cls for cls, _, _ in links.values()}, key=list(EdgeClass).index)
    origin = None if xy is None else (float(xy[:, 0].min()), float(xy[:, 1].min()) - _CELL_H)
    add_legend(dot, notes, present, origin)
    return dot


_CELL_W, _CELL_H = 2.6, 1.7   # inches between neighbouring nodes' boxes in fixed layouts


def _coupling_pairs(graph: SignalGraph, link_pairs: np.ndarray) -> np.ndarray:
    """Undirected node pairs (u < v) the plant couples (A between nodes), else the controller's links."""
    plant, n_nodes = graph.plant, graph.n_nodes
    if plant.A is not None and plant.state_node is not None:
        coo = plant.A.tocoo()
        pairs = np.stack([plant.state_node[coo.row], plant.state_node[coo.col]], axis=1).astype(np.int64)
    elif plant.A is not None and plant.n_states == n_nodes:
        coo = plant.A.tocoo()
        pairs = np.stack([coo.row, coo.col], axis=1).astype(np.int64)
    else:
        pairs = link_pairs.astype(np.int64).reshape(-1, 2)
    pairs = np.sort(pairs[pairs[:, 0] != pairs[:, 1]], axis=1)
    return np.unique(pairs, axis=0) if pairs.size else pairs.reshape(0, 2)


def _network_positions(graph: SignalGraph, link_pairs: np.ndarray) -> np.ndarray | None:
    """Fixed positions (inches, n_nodes x 2) for the network view: a ring (every node of one
    connected coupling graph has two neighbours) on a circle in ring order, a grid (every coupling
    joins row neighbours i, i+1 or column neighbours i, i+cols) as its rows; None otherwise (dot
    lays the network out). Linear in the number of couplings."""
    n = graph.n_nodes
    pairs = _coupling_pairs(graph, link_pairs)
    if n < 3 or pairs.shape[0] == 0:
        return None
    degree = np.bincount(pairs.ravel(), minlength=n)
    if pairs.shape[0] == n and np.all(degree == 2):
        order = _ring_order(n, pairs)
        if order is not None:
            angle = np.empty(n)
            angle[order] = np.pi / 2 - 2 * np.pi * np.arange(n) / n   # node 0 on top, clockwise
            radius = max(n * _CELL_W / (2 * np.pi), _CELL_W)
            return np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    # a lattice (diagonal chords allowed): every coupling within one row and one column; of the
    # widths that fit, the one nearest a square
    fits = []
    for cols in range(2, n):
        if n % cols == 0:
            (ru, cu), (rv, cv) = np.divmod(pairs[:, 0], cols), np.divmod(pairs[:, 1], cols)
            if np.all((np.abs(ru - rv) <= 1) & (np.abs(cu - cv) <= 1)) and np.any(ru != rv) and np.any(ru == rv):
                fits.append(cols)
    if fits:
        cols = min(fits, key=lambda c: (abs(np.log(c * c / n)), c))
        r, c = np.divmod(np.arange(n), cols)
        return np.stack([c * _CELL_W, -r * _CELL_H], axis=1).astype(float)
    return None


def _ring_order(n: int, pairs: np.ndarray) -> np.ndarray | None:
    """The nodes in ring order from node 0 (toward its lower-numbered neighbour's other side), or
    None when the degree-2 graph is several cycles."""
    nbrs = np.full((n, 2), -1, dtype=np.int64)
    fill = np.zeros(n, dtype=np.int64)
    for u, v in pairs.tolist():
        nbrs[u, fill[u]], nbrs[v, fill[v]] = v, u
        fill[u] += 1
        fill[v] += 1
    order, prev, cur = [0], -1, 0
    for _ in range(n - 1):
        a, b = nbrs[cur]
        nxt = int(min(a, b)) if prev < 0 else int(b if a == prev else a)
        if nxt == 0:
            return None
        order.append(nxt)
        prev, cur = cur, nxt
    return np.array(order, dtype=np.int64) if len(set(order)) == n else None


def _node_links(graph: SignalGraph, classes: np.ndarray) -> dict:
    """{(source node, reader node): (class, sorted latencies, link count)}, sorted by the pair."""
    is_link = kind_is(graph.kind, "joins_nodes", True)   # a sensing delay stays inside its node
    links = np.flatnonzero(is_link)
    if links.size == 0:
        return {}
    feeder_edge = np.full(graph.n_blocks, -1, dtype=np.int64)
    into = np.flatnonzero(is_link[graph.dst])
    feeder_edge[graph.dst[into]] = into
    state_node = graph.plant.state_node if graph.plant.state_node is not None else np.zeros(0, dtype=np.int64)
    out: dict = {}
    for b in links:
        b = int(b)
        e = int(feeder_edge[b])
        src = int(graph.source[b])
        if 0 <= src < state_node.size:
            j = int(state_node[src])
        elif e >= 0:
            j = int(graph.node[graph.src[e]])
        else:
            continue
        i = int(graph.node[b])
        cls = EdgeClass(int(classes[e])) if e >= 0 else EdgeClass.FORWARD
        prev = out.get((j, i))
        if prev is None:
            out[(j, i)] = (cls, {int(graph.value[b])}, 1)
        else:
            best = min(prev[0], cls, key=CLASS_PRIORITY.index)
            out[(j, i)] = (best, prev[1] | {int(graph.value[b])}, prev[2] + 1)
    return {pair: (cls, sorted(lat), count) for pair, (cls, lat, count) in sorted(out.items())}
