"""Where the viewer draws the network's nodes: deterministic 2-D positions from the plant's topology (a grid
as a grid, a path as a line, a ring as a circle, small networks by Kamada-Kawai, large ones as breadth-first
layers), the name of the drawing chosen, and the node the page opens on."""

from __future__ import annotations

import math
import re

import numpy as np

__all__ = ["grid_shape", "node_layout", "layout_kind", "first_node", "LAYOUT_SPRING_LIMIT"]

LAYOUT_SPRING_LIMIT = 300  # above this many nodes (or when disconnected) the linear-time layered layout is used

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
