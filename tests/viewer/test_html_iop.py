"""The viewer page of the IOP controller u = Z^-1 Y y (realizations/iop.py) without a browser: `mesocircuit view`
on an IOP spec writes a page whose embedded counts are the IOP analysis's (analysis/iop.py: the four pathway counts,
memory per node, the links carrying u apart from those carrying y), that lists every kept Y and Z gain with the
signal it reads, and a notebook shows the same page for an IOP design."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from mesocircuit.analysis.iop import analyze_iop
from mesocircuit.graph.ir import BlockKind, Role
from mesocircuit.pipeline import run
from mesocircuit.spec.build import spec_from_options

from test_html import embedded

CHAIN = dict(kind="chain", nodes=5, spectral_radius=0.5, horizon=12, input_weight=1.0, feedback="output",
             parametrization="iop", quiet=True)
FLAGS = ["--plant", "chain", "--nodes", "5", "--spectral-radius", "0.5", "--horizon", "12", "--input-weight", "1",
         "--feedback", "output", "--parametrization", "iop", "--quiet"]


@pytest.fixture(scope="module")
def viewed(tmp_path_factory):
    """The page `mesocircuit view` writes for the IOP on a 5-node chain sensed everywhere, and the same design run
    here (the CLI's run is deterministic: one BLAS thread)."""
    folder = tmp_path_factory.mktemp("iop-view")
    done = subprocess.run([sys.executable, "-m", "mesocircuit", "view", *FLAGS, "--out", "v.html"], cwd=folder,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    return run(spec_from_options(**CHAIN)), (folder / "v.html").read_text(encoding="utf-8")


def test_view_writes_a_page_whose_counts_are_the_iop_analysis(viewed):
    result, page = viewed
    data = embedded(page)
    an = analyze_iop(result.compiled)
    realized = an.pathways.realized
    assert data["method"] == "iop-output-feedback" and data["report"]["schema"] == "mesocircuit.iop-report/1"
    assert data["report"]["pathways"]["realized"] == realized
    nodes = data["nodes"]
    assert sum(nodes["forward"]) == realized["forward"] > 0
    assert sum(nodes["predictive"]) == realized["predictive"] > 0
    assert sum(nodes["communicative_in"]) == realized["communicative"] > 0
    assert sum(nodes["sharing_in"]) == realized["sensor_sharing"] > 0
    assert nodes["cells"] == (an.memory.cells_y + an.memory.cells_u).tolist() and sum(nodes["cells"]) > 0
    links, m = data["links"], len(data["actuator_node"])
    ifp, sharing = np.array(links["ifp"]), np.array(links["sharing"])
    assert np.all(ifp != sharing)                                # a link carries u or y, never both
    assert int(ifp.sum()) == an.classes.u_links and int(sharing.sum()) == an.classes.sensor_sharing
    for carried, is_y in zip(links["states"], sharing):
        assert all((s >= m) == bool(is_y) for s in carried)      # y_q is signal n_inputs + q
    # the static summary (readable without scripts) gives the allowed and realized rows
    for key, label in (("communicative", "communicative IFP"), ("sensor_sharing", "sensor sharing")):
        assert (f"<th>{label}</th><td>{an.pathways.allowed[key]}</td><td>{realized[key]}</td>") in page
    assert f"links {an.classes.u_links} carry u (communicative IFP)" in page


def test_every_kept_gain_is_listed_as_Y_or_Z_with_its_signal(viewed):
    result, page = viewed
    data = embedded(page)
    gains, m = data["gains"], len(data["actuator_node"])
    graph = result.compiled.graph
    kept = (graph.kind == BlockKind.GAIN) & np.isin(graph.role, (Role.L_GAIN, Role.Z_GAIN)) & (graph.value != 0)
    assert len(gains["letter"]) == int(np.count_nonzero(kept)) == result.compiled.gains_kept
    assert set(gains["letter"]) == {"Y", "Z"}
    sources = np.cumsum(gains["source_step"])
    for letter, source, k in zip(gains["letter"], sources, gains["k"]):
        assert (source >= m) == (letter == "Y") and (letter == "Y" or k >= 1)   # Z reads past actions only
    # a node's memory patch of another node's action starts one step back (the u link sends u_p'(t-1))
    patch = data["patch"]
    remote_u = [(lat, held[0][0] if held else None) for v, s, lat, held in zip(
        patch["node"], patch["source"], patch["latency"], patch["held"]) if s < m and data["actuator_node"][s] != v]
    assert remote_u and all(lat == 1 for lat, _ in remote_u) and {first for _, first in remote_u} == {2}


def test_a_notebook_shows_an_iop_design_as_the_viewer_page(viewed):
    result, page = viewed
    shown = result.compiled._repr_html_()
    assert shown.startswith("<iframe srcdoc=") and "does not draw" not in shown
    import html

    inner = html.unescape(shown.split('srcdoc="', 1)[1].split('" style=', 1)[0])
    data = embedded(inner)
    assert data["method"] == "iop-output-feedback"
    assert data["report"]["pathways"] == result.report["pathways"] and data["links"] == embedded(page)["links"]


def test_a_graph_file_read_back_shows_the_same_circuit(viewed, tmp_path):
    """`view g.json` of the IOP's graph file: the graph alone gives the same network, counts and gains (the
    costs and the realization check need the maps: the summary says n/a)."""
    from mesocircuit.graph.export_json import write_graph_json

    result, page = viewed
    write_graph_json(result.compiled.graph, tmp_path / "g.json")
    done = subprocess.run([sys.executable, "-m", "mesocircuit", "view", "g.json", "--out", "g.html"], cwd=tmp_path,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    again, first = embedded((tmp_path / "g.html").read_text(encoding="utf-8")), embedded(page)
    assert again["report"]["pathways"]["realized"] == first["report"]["pathways"]["realized"]
    for key in ("nodes", "links", "gains", "patch"):
        assert again[key] == first[key], key
    assert again["report"]["realization"] is None
