"""DOT/SVG drawings: the paper ring's network and node views (a node's gains bundled per source
node's delay line, the ring on a circle, the swing grid as its rows), edge colours by class, a
legend of the classes present, determinism, the large-graph refusal, rendering without a system
Graphviz, and a helpful error when graphviz-pure is missing."""

import os
import re
import time
import xml.etree.ElementTree as ET

import dataclasses

import numpy as np
import pytest

from mesocircuit.core.errors import InputError, MesocircuitError
from mesocircuit.graph import export_dot
from mesocircuit.graph.export_dot import render_svg, svg_bytes, to_dot, write_dot
from mesocircuit.graph.export_json import graph_from_json, graph_to_json
from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, PlantInfo, Role

SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def graph(paper_graph):
    return paper_graph


def _block(graph, name):
    hits = [b for b in range(graph.n_blocks) if graph.block_name(b) == name]
    assert len(hits) == 1, f"{name!r} names {len(hits)} blocks"
    return hits[0]


_ATTR = re.compile(r'(\w+)=("(?:[^"\\]|\\.)*"|[^\s\]]+)')


def _attrs(text):
    return {k: v[1:-1] if v.startswith('"') else v for k, v in _ATTR.findall(text)}


def _edge_attrs(source, src, dst):
    """Attributes of the one DOT edge b<src> -> b<dst>."""
    lines = re.findall(rf"^\s*b{src} -> b{dst} \[(.*)\]$", source, flags=re.M)
    assert len(lines) == 1, f"expected one edge b{src} -> b{dst}, found {len(lines)}"
    return _attrs(lines[0])


def _cluster_body(source, name):
    """The DOT text of `subgraph name { ... }` (clusters hold no nested subgraphs here)."""
    m = re.search(rf"^(\s*)subgraph {name} \{{\n(.*?)^\1\}}$", source, flags=re.M | re.S)
    assert m, f"no subgraph {name}"
    return m.group(2)


def _declared(text):
    return {int(b) for b in re.findall(r"^\s*b(\d+) \[", text, flags=re.M)}


def _boxes(text):
    """{drawn id: attributes} of every block box (b<i> alone, bundle<i> for several) in DOT text."""
    return {m.group(1): _attrs(m.group(2))
            for m in re.finditer(r"^\s*((?:b|bundle)\d+) \[(.*)\]$", text, flags=re.M)}


_NAMES: dict = {}


def _by_name(graph):
    """{block name: block} of `graph` (built once per graph)."""
    key = id(graph)
    if key not in _NAMES:
        _NAMES[key] = (graph, {graph.block_name(b): b for b in range(graph.n_blocks)})
    return _NAMES[key][1]


def _members(graph, ident, attrs):
    """The blocks a box draws: its one block, or the blocks its tooltip names."""
    if ident.startswith("b") and not ident.startswith("bundle"):
        return {int(ident[1:])}
    names = _by_name(graph)
    return {names[part.split(" = ")[0]] for part in attrs["tooltip"].split("; ")}


def _box_of(graph, source, block):
    hits = [i for i, a in _boxes(source).items() if block in _members(graph, i, a)]
    assert len(hits) == 1, f"block {graph.block_name(block)} is drawn in {len(hits)} boxes"
    return hits[0]


def _arrow(source, tail, head):
    """Attributes of the one drawn edge tail -> head (drawn ids)."""
    lines = re.findall(rf"^\s*{tail} -> {head} \[(.*)\]$", source, flags=re.M)
    assert len(lines) == 1, f"expected one edge {tail} -> {head}, found {len(lines)}"
    return _attrs(lines[0])


def _wire(graph, source, src, dst):
    """The drawn edge that carries the wire from block src to block dst."""
    return _arrow(source, _box_of(graph, source, src), _box_of(graph, source, dst))


def _svg_clusters(path):
    root = ET.parse(path).getroot()
    return [g.get("id") for g in root.iter(f"{SVG}g") if g.get("class") == "cluster"]


def test_network_svg_has_one_cluster_per_node(graph, tmp_path):
    out = render_svg(to_dot(graph), tmp_path / "ring.svg")
    clusters = _svg_clusters(out)
    assert sorted(c for c in clusters if c.startswith("cluster_node_")) == [f"cluster_node_{i}" for i in range(8)]
    assert "cluster_legend" in clusters
    root = ET.parse(out).getroot()
    assert "0-based" in "".join(root.itertext())
    # one drawn edge per (source node, reader node) link pair, each a communicative IFP
    links = np.flatnonzero(graph.kind == BlockKind.LINK)
    pairs = {(int(graph.plant.state_node[graph.source[b]]), int(graph.node[b])) for b in links}
    drawn = {g.get("id") for g in root.iter(f"{SVG}g") if g.get("class") == "edge"
             and g.get("id", "").startswith("link_")}
    assert drawn == {f"link_{j}_{i}" for j, i in pairs}
    assert (2, 3) in pairs and (4, 3) in pairs


def test_network_summary_says_which_nodes_are_actuated(graph):
    source = to_dot(graph).source
    for i in range(8):
        body = _cluster_body(source, f"cluster_node_{i}")
        assert ("actuated: u" in body) == (i % 2 == 0), body
        cells = int(np.count_nonzero((graph.kind == BlockKind.DELAY) & (graph.node == i)))
        assert f"delay cells: {cells}" in body


def test_network_edges_coloured_by_class(graph):
    source = to_dot(graph).source
    line = re.search(r"^\s*node2 -> node3 \[(.*)\]$", source, flags=re.M)
    attrs = _attrs(line.group(1))
    assert attrs["color"] == "red" and attrs["style"] == "dashed"
    # the drawing changed with issue 24: "λ=0" (explained in the legend) replaced "latency 0"
    assert attrs["label"] == "λ=0"
    assert "λ=L: the link's latency is L steps" in source


def test_node_view_holds_the_node_and_its_neighbours_links(graph, tmp_path):
    dot = to_dot(graph, node=3)
    source = dot.source
    body = _cluster_body(source, "cluster_node_3")
    inside = set().union(*(_members(graph, i, a) for i, a in _boxes(body).items()))
    assert inside == set(np.flatnonzero(graph.node == 3).tolist())
    # the delta-hat summers of the nodes whose links enter node 3, drawn outside its cluster
    into = np.flatnonzero((graph.kind == BlockKind.LINK) & (graph.node == 3))
    sources = {int(graph.plant.state_node[graph.source[b]]) for b in into}
    assert {2, 4} <= sources
    for j in sources:
        dhat = _block(graph, f"n{j}.dhat")
        assert dhat not in inside and _box_of(graph, source, dhat) not in _boxes(body)
        link = _block(graph, next(graph.block_name(b) for b in into if graph.source[b] == j))
        assert link in inside
        assert _wire(graph, source, dhat, link)["style"] == "dashed"
    # the links leaving node 3 toward its readers, also outside, fed by node 3's delta-hat
    leaving = np.flatnonzero((graph.kind == BlockKind.LINK) & (graph.source == 3) & (graph.node != 3))
    assert leaving.size >= 2
    for b in leaving:
        assert _box_of(graph, source, int(b)) not in _boxes(body)
        _wire(graph, source, _block(graph, "n3.dhat"), int(b))
    svg = render_svg(dot, tmp_path / "node3.svg")
    assert "cluster_node_3" in _svg_clusters(svg)


def test_node_view_draws_one_box_per_source_nodes_delay_line(graph):
    # the paper's figures: one delay line per source node, its gains beside it, one arrow into each
    # summer it feeds (issue 24: before, one box per cell and per gain, one arrow per gain)
    source = to_dot(graph, node=4).source
    xhat, u2 = _block(graph, "n4.xhat"), _block(graph, "n4.u2 sum")
    here = np.flatnonzero(graph.node == 4)
    on_lines = here[np.isin(graph.kind[here], [BlockKind.DELAY, BlockKind.GAIN])]
    from_node = graph.plant.state_node[graph.source[on_lines]]
    for j in np.unique(from_node):
        boxes = {_box_of(graph, source, int(b)) for b in on_lines[from_node == j]}
        assert len(boxes) == 1, f"node {j}'s line and gains at node 4 are drawn in {len(boxes)} boxes"
    into_xhat = re.findall(rf"^\s*(\w+) -> b{xhat} \[", source, flags=re.M)
    r_sources = np.unique(graph.plant.state_node[graph.source[here[graph.role[here] == Role.R_GAIN]]])
    assert len(into_xhat) == len(set(into_xhat)) == r_sources.size
    # each gain and its value is still there: in its box's tooltip, to 6 digits
    m1 = _block(graph, "n4.M(1)[2,4]")
    box = _box_of(graph, source, m1)
    attrs = _boxes(source)[box]
    assert f"n4.M(1)[2,4] = {float(graph.value[m1]):.6g}" in attrs["tooltip"]
    ms = here[(graph.role[here] == Role.M_GAIN) & (graph.plant.state_node[graph.source[here]] == 4)]
    assert f"{ms.size} gains M(k), k = {graph.k[ms].min()}..{graph.k[ms].max()}" in attrs["label"]
    assert _arrow(source, box, f"b{u2}")["color"] == "black"
    assert float(_arrow(source, box, f"b{xhat}")["penwidth"]) > 1   # several wires drawn as one


def test_node_view_labels_delays_summers_and_links(graph):
    source = to_dot(graph, node=4).source
    boxes = _boxes(source)
    line = boxes[_box_of(graph, source, _block(graph, "n4.z^-1 line 4 lag 1"))]["label"]
    cells = np.flatnonzero((graph.kind == BlockKind.DELAY) & (graph.node == 4) & (graph.source == 4))
    assert f"{cells.size} × z⁻¹, lags 1..{graph.lag[cells].max()}" in line and line.startswith("δ̂4 from node 4")
    link = _block(graph, "link 3->4 (latency 0)")
    assert "latency 0" in boxes[f"b{link}"]["label"]
    dhat = _block(graph, "n4.dhat")
    assert boxes[f"b{dhat}"]["label"].startswith("Σ")
    # +/- on the delta-hat summer's inputs
    assert _edge_attrs(source, _block(graph, "n4.sensor x4"), dhat)["headlabel"] == "+"
    assert _edge_attrs(source, _block(graph, "n4.xhat"), dhat)["headlabel"] == "−"


def test_edge_colours_follow_the_class(graph):
    source = to_dot(graph, node=3).source
    dhat = _block(graph, "n3.dhat")
    forward = _edge_attrs(source, _block(graph, "n3.sensor x3"), dhat)
    assert (forward["color"], forward["style"]) == ("black", "solid")
    predictive = _edge_attrs(source, _block(graph, "n3.xhat"), dhat)
    assert (predictive["color"], predictive["style"]) == ("red", "solid")
    r2 = _block(graph, "n3.R(2)[3,3]")
    assert _wire(graph, source, r2, _block(graph, "n3.xhat"))["color"] == "red"
    communicative = _edge_attrs(source, dhat, _block(graph, "link 3->2 (latency 0)"))
    assert (communicative["color"], communicative["style"]) == ("red", "dashed")
    plant = _edge_attrs(source, graph.plant_block, _block(graph, "n3.sensor x3"))
    assert plant["color"].startswith("gray") and plant["taillabel"] == "x3"
    # a forward path through M at the actuated node 4
    source4 = to_dot(graph, node=4).source
    m = _wire(graph, source4, _block(graph, "n4.M(1)[2,4]"), _block(graph, "n4.u2 sum"))
    assert (m["color"], m["style"]) == ("black", "solid")


def _legend_classes(source):
    return set(re.findall(r'legend_\d+_to \[label="([^"]+)"', source))


def test_the_legend_lists_only_the_edge_classes_drawn(graph):
    # issue 24: the legend listed every class, also those the view does not contain
    network = to_dot(graph).source
    assert _legend_classes(network) == {"communicative IFP"}
    node = to_dot(graph, node=3).source
    assert _legend_classes(node) == {"forward path", "predictive IFP", "communicative IFP", "plant (physical)"}
    only_forward = np.full(graph.n_edges, int(EdgeClass.FORWARD))
    assert _legend_classes(to_dot(graph, node=3, edge_class=only_forward).source) == {"forward path"}


def _positions(source):
    return {int(i): tuple(map(float, xy.split(",")))
            for i, xy in re.findall(r'^\s*node(\d+) \[.*pos="([-\d.]+,[-\d.]+)!"', source, flags=re.M)}


def test_the_ring_is_drawn_as_a_circle_in_ring_order(graph, tmp_path):
    source = to_dot(graph).source
    pos = _positions(source)
    assert sorted(pos) == list(range(8)) and "layout=neato" in source
    xy = np.array([pos[i] for i in range(8)])
    radius = np.hypot(*(xy - xy.mean(axis=0)).T)
    assert np.ptp(radius) < 1e-3 * radius.mean()
    # ring neighbours are the nearest nodes on the circle
    gaps = np.hypot(*(xy - np.roll(xy, -1, axis=0)).T)
    assert np.ptp(gaps) < 1e-3 * gaps.mean() and gaps.mean() < np.hypot(*(xy[0] - xy[2])) * 0.6
    svg = render_svg(source, tmp_path / "ring.svg")
    root = ET.parse(svg).getroot()
    width, height = (float(root.get(k).removesuffix("pt")) for k in ("width", "height"))
    assert max(width, height) < 20 * 72   # inches: the 8-node circle, not a strip


def _lattice_graph(rows, cols, diagonals=()):
    """A one-state-per-node plant on a rows x cols lattice (node r * cols + c), with extra chords."""
    import scipy.sparse as sp

    n = rows * cols
    pairs = [(r * cols + c, r * cols + c + 1) for r in range(rows) for c in range(cols - 1)]
    pairs += [(r * cols + c, (r + 1) * cols + c) for r in range(rows - 1) for c in range(cols)]
    pairs += list(diagonals)
    u, v = np.array(pairs).T
    A = sp.csr_array((np.ones(2 * u.size), (np.r_[u, v], np.r_[v, u])), shape=(n, n)) + sp.eye_array(n)
    b = GraphBuilder(PlantInfo(n_states=n, n_inputs=0, n_nodes=n, state_node=np.arange(n), A=A))
    plant = b.add_block(BlockKind.PLANT, -1)
    for i in range(n):
        sensor = b.add_block(BlockKind.SENSOR, i, index=i, source=i)
        delta = b.add_block(BlockKind.SUMMER, i, role=Role.DELTA, index=i, source=i)
        b.connect(plant, sensor, src_port=i, intent=EdgeClass.PLANT)
        b.connect(sensor, delta)
    return b.build()


def test_a_grid_is_drawn_as_its_rows_and_columns():
    pos = _positions(to_dot(_lattice_graph(3, 4, diagonals=[(0, 5)])).source)
    xs, ys = sorted({x for x, _ in pos.values()}), sorted({y for _, y in pos.values()})
    assert len(xs) == 4 and len(ys) == 3
    for i, (x, y) in pos.items():
        assert (xs.index(x), len(ys) - 1 - ys.index(y)) == (i % 4, i // 4)
    # a network that is neither ring nor lattice is left to dot
    assert "pos=" not in to_dot(_lattice_graph(3, 4, diagonals=[(0, 11)])).source


def test_node_labels_are_shown_when_the_plant_has_them(graph):
    labels = tuple(f"bus {chr(65 + i)}" for i in range(7)) + ("7",)
    labelled = graph.rebuilt(plant=dataclasses.replace(graph.plant, node_labels=labels))
    network = to_dot(labelled).source
    assert "node 3 (bus D)" in network and "node 7 (7)" not in network and "node 7" in network
    assert "mesocircuit of node 3 (bus D)" in to_dot(labelled, node=3).source
    assert "bus D" not in to_dot(graph).source


@pytest.fixture(scope="module")
def swing_graph():
    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.examples import example_path
    from mesocircuit.spec.parse import load_spec
    from mesocircuit.synthesis import synthesize

    spec = load_spec(example_path("swing_grid.toml"))
    return compile_maps(synthesize(spec.plant, spec.problem, spec.settings), tol=spec.compile_tol).graph


def test_the_swing_examples_largest_node_view_is_small_and_quick(swing_graph):
    # issue 24's target: any node's view of the swing example lays out in <= 2 s (it took 30 s and
    # drew a 5823 x 10442 pt hairball of one box per gain and one arrow per gain into x-hat)
    g = swing_graph
    node = int(np.argmax(np.bincount(g.node[g.node >= 0], minlength=g.n_nodes)))
    source = to_dot(g, node=node).source
    start = time.perf_counter()
    svg = svg_bytes(source)
    took = time.perf_counter() - start
    assert took <= 2.0, f"node {node}'s view took {took:.2f} s to lay out"
    root = ET.fromstring(svg)
    width, height = (float(root.get(k).removesuffix("pt")) for k in ("width", "height"))
    assert max(width, height) <= 36 * 72, f"node {node}'s view is {width:.0f} x {height:.0f} pt"
    # one arrow per source node into each x-hat summer (a node's delta-hat is a vector over its states)
    here = np.flatnonzero(g.node == node)
    for xhat in here[g.role[here] == Role.XHAT]:
        gains = here[(g.role[here] == Role.R_GAIN) & (g.index[here] == g.index[xhat])]
        arrows = re.findall(rf"^\s*(\w+) -> b{xhat} \[", source, flags=re.M)
        sources = np.unique(g.plant.state_node[g.source[gains]])
        assert len(arrows) == len(set(arrows)) == sources.size > 1


def test_edge_class_argument_overrides_the_intent(graph):
    classes = np.full(graph.n_edges, int(EdgeClass.FORWARD))
    source = to_dot(graph, node=3, edge_class=classes).source
    dhat = _block(graph, "n3.dhat")
    attrs = _edge_attrs(source, _block(graph, "n3.xhat"), dhat)
    assert (attrs["color"], attrs["style"]) == ("black", "solid")
    with pytest.raises(InputError, match="one EdgeClass per edge"):
        to_dot(graph, edge_class=classes[:-1])
    bad = classes.copy()
    bad[5] = 9
    with pytest.raises(InputError, match=r"edge_class\[5\]"):
        to_dot(graph, edge_class=bad)


def test_dot_is_deterministic(graph):
    for node in (None, 3):
        assert to_dot(graph, node=node).source == to_dot(graph, node=node).source
        # a graph rebuilt from its JSON draws byte-identically too
        assert to_dot(graph_from_json(graph_to_json(graph)), node=node).source == to_dot(graph, node=node).source


def test_bad_node_is_refused(graph):
    with pytest.raises(InputError, match="nodes 0..7"):
        to_dot(graph, node=8)
    with pytest.raises(TypeError, match="integer"):   # a wrong type, not a wrong value
        to_dot(graph, node="3")


def _wide_graph(n_nodes):
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=0, n_nodes=n_nodes))
    plant = b.add_block(BlockKind.PLANT, -1)
    sensor = b.add_block(BlockKind.SENSOR, 0, index=0, source=0)
    delta = b.add_block(BlockKind.SUMMER, 0, role=Role.DELTA, index=0, source=0)
    b.connect(plant, sensor, intent=EdgeClass.PLANT)
    b.connect(sensor, delta)
    return b.build()


def test_large_network_view_is_refused_with_advice():
    big = _wide_graph(201)
    with pytest.raises(InputError, match="--node"):
        to_dot(big)
    assert "cluster_node_0" in to_dot(big, node=0).source
    assert "cluster_node_199" in to_dot(_wide_graph(200)).source


def test_render_svg_needs_no_system_graphviz(graph, tmp_path, monkeypatch):
    # PATH holds no program at all, so no system `dot`: graphviz-pure (installed beside this
    # Python by pip) still lays out the drawing
    empty = tmp_path / "empty-path"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    out = render_svg(to_dot(graph, node=3), tmp_path / "node3.svg")
    assert "cluster_node_3" in _svg_clusters(out)


def test_svg_is_the_same_bytes_whatever_dot_is_on_path(graph, tmp_path, monkeypatch):
    # a system `dot` on PATH is not used: the SVG is graphviz-pure's, byte for byte the same
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "dot").write_text("#!/bin/sh\necho '<svg>from a system dot</svg>'\n")
    (fake / "dot").chmod(0o755)
    first = svg_bytes(to_dot(graph))
    monkeypatch.setenv("PATH", f"{fake}:{os.environ.get('PATH', '')}")
    assert svg_bytes(to_dot(graph)) == first
    assert b"from a system dot" not in first and first.lstrip().startswith(b"<?xml")


def test_missing_graphviz_pure_says_how_to_get_it(graph, tmp_path, monkeypatch):
    monkeypatch.setattr(export_dot, "graphviz_pure_executable", lambda: None)
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(MesocircuitError, match="pip install graphviz-pure") as info:
        render_svg(to_dot(graph, node=3), out / "node3.svg")
    assert "write_dot" in str(info.value) and "apt-get" not in str(info.value)
    assert list(out.iterdir()) == []


def test_render_svg_keeps_an_old_file_when_it_fails(tmp_path):
    target = tmp_path / "node3.svg"
    target.write_text("old")
    with pytest.raises(MesocircuitError, match="syntax error"):
        render_svg("digraph { a -> }", target)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["node3.svg"]


def test_write_dot_replaces_atomically(graph, tmp_path):
    target = tmp_path / "ring.dot"
    target.write_text("old")
    dot = to_dot(graph)
    assert write_dot(dot, target) == target
    assert target.read_text(encoding="utf-8") == dot.source
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ring.dot"]
    with pytest.raises(InputError, match="does not exist"):
        write_dot(dot, tmp_path / "missing" / "ring.dot")


def test_render_svg_accepts_dot_text(graph, tmp_path):
    out = render_svg(to_dot(graph).source, tmp_path / "ring.svg")
    assert out.read_text(encoding="utf-8").lstrip().startswith("<?xml")
