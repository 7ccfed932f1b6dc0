"""Where the viewer puts the nodes: the plant's own shape (a ring as a circle, a grid as its grid) and,
for large or disconnected networks, a layered layout computed in linear time (a 10^4-node ring used to
hang for minutes in a spectral layout)."""

from __future__ import annotations


import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from mesocircuit.viewer.layout import _layered_layout, grid_shape, node_layout


def embedded(page: str) -> dict:
    import json
    import re

    return json.loads(re.search(r'<script id="mc-data" type="application/json">(.*?)</script>', page, re.S).group(1))


def _ring_with_chords(n: int, hops: int) -> np.ndarray:
    i = np.arange(n)
    return np.sort(np.concatenate([np.stack([i, (i + h) % n], axis=1) for h in range(1, hops + 1)]), axis=1)


def _on_a_circle(x, y) -> bool:
    xy = np.stack([x, y], axis=1)
    r = np.linalg.norm(xy - xy.mean(axis=0), axis=1)
    return float(np.ptp(r)) <= 1e-3 * float(r.mean()) + 0.2  # positions are rounded to 0.1 of 1000


def test_a_ring_controller_with_two_hop_links_is_drawn_as_the_plant_ring(paper_ring_page):
    # the paper ring's controller reads 2-hop neighbours; the layout follows the plant, a circle
    data = embedded(paper_ring_page[1])
    assert _on_a_circle(data["nodes"]["x"], data["nodes"]["y"])


def test_a_grid_plant_is_drawn_as_its_grid(make_page):
    from mesocircuit.spec import load_spec

    spec = load_spec("examples/paper_ring.toml").with_overrides(quiet=True, kind="grid", rows=3, cols=4,
                                                                 actuated="all", locality=1, horizon=8)
    _, page = make_page(spec)
    nodes = embedded(page)["nodes"]
    x, y = np.array(nodes["x"]), np.array(nodes["y"])
    r, c = np.divmod(np.arange(12), 4)
    step = x[1] - x[0]
    assert step > 0
    assert np.allclose(x, c * step, atol=0.11) and np.allclose(y, (2 - r) * step, atol=0.11)


def test_grid_shape_needs_the_name_and_the_edges_to_agree():
    rows, cols = 3, 4
    idx = np.arange(rows * cols).reshape(rows, cols)
    edges = np.concatenate([np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
                            np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1)])
    assert grid_shape("grid3x4", 12, edges) == (3, 4)
    assert grid_shape("grid3x4-jitter0.1-seed2", 12, edges) == (3, 4)
    assert grid_shape("grid4x3", 12, edges) is None           # the name lies about the shape
    assert grid_shape("grid3x4", 12, np.r_[edges, [[0, 5]]]) is None   # an edge no grid has
    assert grid_shape("my_grid3x4", 12, edges) is None
    wrap = np.r_[edges, np.stack([idx[:, -1], idx[:, 0]], 1), np.stack([idx[-1], idx[0]], 1)]
    assert grid_shape("torus3x4", 12, wrap) == (3, 4) and grid_shape("grid3x4", 12, wrap) is None


def test_a_large_network_gets_a_finite_layout_inside_the_canvas():
    # 2 x 10^4 nodes, each joined to its 1- and 2-hop ring neighbours (what a d = 2 controller's links
    # give): the old spectral layout took minutes at 10^4 nodes
    n = 20000
    edges = _ring_with_chords(n, 2)
    xy = node_layout(n, edges)  # no spectral layout (minutes at 10^4 nodes); its time is not asserted here
    assert xy.shape == (n, 2) and np.all(np.isfinite(xy))
    assert xy.min() >= 0 and xy.max() <= 1000


def test_layered_layout_keeps_neighbours_one_layer_apart_and_nodes_apart():
    rng = np.random.default_rng(3)
    n = 600
    # three components (two random sparse graphs and a path) and a few isolated nodes
    parts = [rng.integers(0, 250, size=(400, 2)), 250 + rng.integers(0, 250, size=(300, 2)),
             np.stack([np.arange(500, 590), np.arange(501, 591)], axis=1)]
    edges = np.concatenate(parts)
    edges = edges[edges[:, 0] != edges[:, 1]]
    adj = sp.csr_array((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]])),
                       shape=(n, n))
    n_comp, comp = csgraph.connected_components(adj, directed=False)
    xy = _layered_layout(adj, n_comp, comp)
    # breadth-first layers: an edge joins the same or the next layer (x is the layer plus a shelf offset)
    assert np.all(np.abs(xy[edges[:, 0], 0] - xy[edges[:, 1], 0]) <= 1.0)
    # no two nodes share a position, and components do not overlap
    assert np.unique(xy, axis=0).shape[0] == n
    boxes = [(xy[comp == c].min(axis=0), xy[comp == c].max(axis=0)) for c in range(n_comp)]
    for a in range(n_comp):
        for b in range(a + 1, n_comp):
            (lo_a, hi_a), (lo_b, hi_b) = boxes[a], boxes[b]
            assert np.any(hi_a < lo_b) or np.any(hi_b < lo_a)
    # the path is drawn as a straight line of 91 distinct layers
    path = np.arange(500, 591)
    assert np.unique(xy[path, 0]).size == path.size and np.ptp(xy[path, 1]) == 0


def test_a_chain_is_drawn_as_a_line_and_the_page_opens_on_its_busiest_actuated_node(make_page):
    # issue 31: a chain was one diagonal line with every link on top of the others
    from mesocircuit.spec import load_spec

    spec = load_spec("examples/paper_ring.toml").with_overrides(quiet=True, kind="chain", nodes=8,
                                                                 actuated=[0, 2, 4, 6], locality=2, horizon=10)
    _, page = make_page(spec)
    data = embedded(page)
    x, y = np.array(data["nodes"]["x"]), np.array(data["nodes"]["y"])
    assert data["layout"] == "path"
    assert np.ptp(y) == 0 and np.all(np.diff(x) > 0)   # node i at place i along one horizontal line
    links = data["links"]
    degree = np.bincount(np.r_[links["source"], links["target"]], minlength=8)
    actuated = np.flatnonzero(data["nodes"]["actuated"])
    assert data["first_node"] == actuated[np.argmax(degree[actuated])]


def test_layout_kind_names_the_drawing_of_each_topology():
    from mesocircuit.viewer.layout import layout_kind

    path = np.stack([np.arange(5), np.arange(1, 6)], axis=1)
    assert layout_kind(6, path) == "path"
    assert layout_kind(6, np.r_[path, [[0, 5]]]) == "ring"
    assert layout_kind(6, np.r_[path, [[0, 2]]]) == "force"
    assert layout_kind(12, np.zeros((0, 2)), shape=(3, 4)) == "grid"
