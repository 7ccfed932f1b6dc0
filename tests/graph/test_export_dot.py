"""DOT/SVG drawings: the paper ring's network and node views, edge colours by class, determinism,
the large-graph refusal, rendering without a system Graphviz, and a helpful error when
graphviz-pure is missing."""

import os
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from mesocircuit.errors import InputError, MesocircuitError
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
    assert attrs["label"] == "latency 0"


def test_node_view_holds_the_node_and_its_neighbours_links(graph, tmp_path):
    dot = to_dot(graph, node=3)
    source = dot.source
    inside = _declared(_cluster_body(source, "cluster_node_3"))
    assert inside == set(np.flatnonzero(graph.node == 3).tolist())
    outside = _declared(source) - inside
    # the delta-hat summers of the nodes whose links enter node 3, drawn outside its cluster
    into = np.flatnonzero((graph.kind == BlockKind.LINK) & (graph.node == 3))
    sources = {int(graph.plant.state_node[graph.source[b]]) for b in into}
    assert {2, 4} <= sources
    for j in sources:
        dhat = _block(graph, f"n{j}.dhat")
        assert dhat in outside
        link = _block(graph, next(graph.block_name(b) for b in into if graph.source[b] == j))
        assert link in inside
        assert _edge_attrs(source, dhat, link)["style"] == "dashed"
    # the links leaving node 3 toward its readers, also outside, fed by node 3's delta-hat
    leaving = np.flatnonzero((graph.kind == BlockKind.LINK) & (graph.source == 3) & (graph.node != 3))
    assert leaving.size >= 2
    for b in leaving:
        assert int(b) in outside
        _edge_attrs(source, _block(graph, "n3.dhat"), int(b))
    svg = render_svg(dot, tmp_path / "node3.svg")
    assert "cluster_node_3" in _svg_clusters(svg)


def test_node_view_labels_gains_delays_summers_and_links(graph):
    source = to_dot(graph, node=4).source
    m1 = _block(graph, "n4.M(1)[2,4]")
    value = float(graph.value[m1])
    decl = re.search(rf"^\s*b{m1} \[(.*)\]$", source, flags=re.M).group(1)
    assert _attrs(decl)["label"] == f"M(1) {value:.3g}"
    r3 = _block(graph, "n4.R(3)[4,4]")
    decl = re.search(rf"^\s*b{r3} \[(.*)\]$", source, flags=re.M).group(1)
    assert _attrs(decl)["label"] == f"R(3) {float(graph.value[r3]):.3g}"
    cell = _block(graph, "n4.z^-1 line 4 lag 1")
    decl = re.search(rf"^\s*b{cell} \[(.*)\]$", source, flags=re.M).group(1)
    assert _attrs(decl)["label"] == "z⁻¹"
    link = _block(graph, "link 3->4 (latency 0)")
    decl = re.search(rf"^\s*b{link} \[(.*)\]$", source, flags=re.M).group(1)
    assert "latency 0" in _attrs(decl)["label"]
    dhat = _block(graph, "n4.dhat")
    assert _attrs(re.search(rf"^\s*b{dhat} \[(.*)\]$", source, flags=re.M).group(1))["label"].startswith("Σ")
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
    assert _edge_attrs(source, r2, _block(graph, "n3.xhat"))["color"] == "red"
    communicative = _edge_attrs(source, dhat, _block(graph, "link 3->2 (latency 0)"))
    assert (communicative["color"], communicative["style"]) == ("red", "dashed")
    plant = _edge_attrs(source, graph.plant_block, _block(graph, "n3.sensor x3"))
    assert plant["color"].startswith("gray") and plant["taillabel"] == "x3"
    # a forward path through M at the actuated node 4
    source4 = to_dot(graph, node=4).source
    m = _edge_attrs(source4, _block(graph, "n4.M(1)[2,4]"), _block(graph, "n4.u2 sum"))
    assert (m["color"], m["style"]) == ("black", "solid")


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
    with pytest.raises(InputError, match="integer"):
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
