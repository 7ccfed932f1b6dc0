"""The viewer page without a browser: self-contained (no external URL), deterministic, and its
embedded data agrees with the report (counts, memory per node, links, gains)."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from mesocircuit.realizations.compile import compile_maps
from mesocircuit.graph.ir import BlockKind
from mesocircuit.spec import load_spec
from mesocircuit.synthesis import Plant, SynthesisProblem, synthesize
from mesocircuit.viewer import to_html

PAPER_RING = "examples/paper_ring.toml"

_URL_ATTR = re.compile(r"""\b(?:src|href)\s*=\s*["']?\s*(?:[a-z][a-z0-9+.-]*:)?//""", re.IGNORECASE)
_CSS_URL = re.compile(r"""url\(\s*["']?\s*(?:https?:)?//""", re.IGNORECASE)


def embedded(page: str) -> dict:
    """The page's data: #mc-data (parsed at load) merged with #mc-detail (parsed on first click)."""
    found = {}
    for name in ("mc-data", "mc-detail"):
        m = re.search(rf'<script id="{name}" type="application/json">(.*?)</script>', page, re.S)
        assert m, f"the page embeds #{name}"
        found[name] = json.loads(m.group(1))
    return {**found["mc-data"], **found["mc-detail"]}


def test_page_requests_nothing_from_another_host(paper_ring_page):
    _, page = paper_ring_page
    assert not _URL_ATTR.search(page), "a src/href points to another host"
    assert not _CSS_URL.search(page), "a style sheet loads a remote url()"
    assert "<script src" not in page and "<link " not in page  # every script and style is inline
    assert 'id="mesocircuit"' in page


def test_remote_url_detector_catches_what_it_should():
    assert _URL_ATTR.search('<script src="https://cdn.example.org/x.js"></script>')
    assert _URL_ATTR.search("<a href=//example.org>")
    assert not _URL_ATTR.search('<a href="#mc-panel">')


def test_embedded_counts_equal_the_report(paper_ring_page):
    result, page = paper_ring_page
    data = embedded(page)
    report = result.report
    assert data["report"] == report
    nodes = data["nodes"]
    realized = report["pathways"]["realized"]
    # per-node facts add up to the report's realized pathway counts and memory
    assert sum(nodes["forward"]) == realized["forward"]
    assert sum(nodes["predictive"]) == realized["predictive_ifp"]
    assert sum(nodes["communicative_in"]) == realized["communicative_ifp"]
    assert nodes["cells"] == report["memory"]["per_node"]
    assert sum(nodes["actuated"]) == len(report["plant"]["actuated_nodes"])
    # every nonzero gain of the graph is embedded once
    graph = result.compiled.graph
    n_gains = int(np.count_nonzero((graph.kind == BlockKind.GAIN) & (graph.value != 0)))
    assert len(data["gains"]["value"]) == n_gains == report["compile"]["gains_kept"]
    # one network link per (source node, reader) pair read across nodes
    assert len(data["links"]["source"]) == report["pathways"]["links"]["realized"]


def test_memory_patch_runs_hold_every_cell(paper_ring_page):
    result, page = paper_ring_page
    data = embedded(page)
    cells = np.zeros(data["n_nodes"], dtype=int)
    for node, runs in zip(data["patch"]["node"], data["patch"]["held"]):
        cells[node] += sum(hi - lo + 1 for lo, hi in runs)
    assert cells.tolist() == result.report["memory"]["per_node"]


def test_same_spec_gives_the_same_bytes(paper_ring_page, make_page):
    _, page = paper_ring_page
    _, again = make_page(load_spec(PAPER_RING).with_overrides(quiet=True))
    assert page == again


def test_page_is_the_same_in_a_fresh_process(paper_ring_page, tmp_path):
    _, page = paper_ring_page
    out = tmp_path / "ring.html"
    subprocess.run([sys.executable, "-m", "mesocircuit.cli", "compile", PAPER_RING, "--quiet", "--html", str(out)],
                   check=True, capture_output=True)
    assert out.read_text(encoding="utf-8") == page


@pytest.mark.parametrize("method", ["lqr", "mdesign"])
def test_lqr_and_mdesign_pages(method, make_page):
    result, page = make_page(load_spec(PAPER_RING).with_overrides(quiet=True, method=method))
    data = embedded(page)
    assert data["method"] == method
    assert set(data["gains"]["letter"]) <= ({"K"} if method == "lqr" else {"M"})
    assert sum(data["nodes"]["predictive"]) == 0 and sum(data["nodes"]["communicative_in"]) == 0
    assert sum(data["nodes"]["forward"]) == result.report["pathways"]["realized"]["forward"]


def test_multi_state_nodes():
    # 3 nodes on a chain, 2 states each (position, velocity), actuators at the velocities of nodes 0 and 2
    import scipy.sparse as sp
    import networkx as nx

    n_nodes = 3
    A = np.zeros((6, 6))
    for i in range(n_nodes):
        A[2 * i, 2 * i], A[2 * i, 2 * i + 1], A[2 * i + 1, 2 * i + 1] = 1.05, 0.1, 0.9
    for i in range(n_nodes - 1):
        A[2 * i + 1, 2 * (i + 1)] = A[2 * (i + 1) + 1, 2 * i] = 0.05
    B = np.zeros((6, 2))
    B[1, 0] = B[5, 1] = 1.0
    plant = Plant(A=sp.csr_array(A), B=sp.csr_array(B), state_node=np.repeat(np.arange(n_nodes), 2),
                  actuator_node=np.array([0, 2]), topology=nx.path_graph(n_nodes), name="twostate")
    maps = synthesize(plant, SynthesisProblem(horizon=12))
    compiled = compile_maps(maps)
    data = embedded(to_html(compiled))
    assert data["n_nodes"] == 3 and data["n_states"] == 6
    assert data["nodes"]["states"] == [[0, 1], [2, 3], [4, 5]]
    assert data["nodes"]["actuators"] == [[0], [], [1]]
    # the patch names states (not nodes) as sources, and each state's node is known to the page
    assert set(data["patch"]["source"]) <= set(range(6))
    assert data["state_node"] == [0, 0, 1, 1, 2, 2]


def test_view_of_a_graph_json_says_what_it_cannot_know(paper_ring_page, tmp_path):
    from mesocircuit.cli import main

    graph_json, out = tmp_path / "g.json", tmp_path / "g.html"
    assert main(["compile", PAPER_RING, "--quiet", "--graph-json", str(graph_json)]) == 0
    assert main(["view", str(graph_json), "--out", str(out)]) == 0
    data = embedded(out.read_text(encoding="utf-8"))
    result, _ = paper_ring_page
    assert data["report"]["pathways"]["realized"] == result.report["pathways"]["realized"]
    assert data["nodes"]["cells"] == result.report["memory"]["per_node"]
    assert "cost" not in data["report"]  # no maps in a graph file: the page shows n/a, not 0
    assert "n/a" in out.read_text(encoding="utf-8")


def test_view_refuses_an_unwritable_output_before_any_work(tmp_path, capsys):
    from mesocircuit.cli import main

    code = main(["view", PAPER_RING, "--out", str(tmp_path / "missing" / "x.html")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "x.html" in err[0]


def test_api_and_notebook_display(paper_compiled):
    import mesocircuit as mc

    compiled = paper_compiled
    page = mc.to_html(compiled)
    data = embedded(page)
    assert data["nodes"]["cells"] == [int(v) for v in mc.analyze(compiled.graph).memory.cells_per_node]
    # with the compiled controller's maps the page knows the allowed counts too
    assert data["report"]["pathways"]["allowed"]["communicative_ifp"] >= data["report"]["pathways"]["realized"][
        "communicative_ifp"] > 0
    frame = compiled._repr_html_()
    assert frame.startswith("<iframe srcdoc=") and "&lt;div id=&quot;mesocircuit&quot;" in frame


def test_sensing_delay_elements_are_not_network_links():
    # with s = 1 every sensor reaches its own controller through a latency-1 element inside the node
    from mesocircuit.pipeline import run

    spec = load_spec(PAPER_RING).with_overrides(quiet=True, locality=4, sense_delay=1)
    result = run(spec)
    data = embedded(to_html(result.compiled, report=result.report))
    assert len(data["links"]["source"]) == result.report["pathways"]["links"]["realized"]
    assert all(s != t for s, t in zip(data["links"]["source"], data["links"]["target"]))
    assert data["nodes"]["cells"] == result.report["memory"]["per_node"]
    assert sum(data["nodes"]["communicative_in"]) == result.report["pathways"]["realized"]["communicative_ifp"]


def test_a_compiled_controller_without_a_report_shows_its_maps_costs(paper_compiled):
    """mc.to_html(compiled) (no run() report) still shows the H2 and normalized cost its maps know."""
    data = embedded(to_html(paper_compiled))
    cost = data["report"]["cost"]
    assert cost["h2"] == pytest.approx(paper_compiled.maps.h2_cost, rel=1e-12)
    assert cost["normalized"] == pytest.approx(paper_compiled.maps.normalized_cost, rel=1e-12)
