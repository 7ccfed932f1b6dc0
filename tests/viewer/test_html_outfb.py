"""The viewer page of an output-feedback controller (DESIGN.md section 9) without a browser: its embedded
data adds up to the report (the four pathway counts, memory per node), keeps the links carrying y (sensor
sharing) apart from those carrying beta (communicative IFP), and lists every kept gain of the circuit."""

from __future__ import annotations

import numpy as np
import pytest

from mesocircuit.examples import example_path
from mesocircuit.graph.ir import BlockKind, Role
from mesocircuit.pipeline import run
from mesocircuit.spec import load_spec
from mesocircuit.viewer import html_for_graph

from test_html import embedded


@pytest.fixture(scope="module")
def even_page():
    spec = load_spec(example_path("paper_ring")).with_overrides(quiet=True, locality=3, horizon=10)
    result = run(spec.with_overrides(feedback="output", sensed="even"))
    return result, result.html()


def test_embedded_counts_equal_the_report(even_page):
    result, page = even_page
    data = embedded(page)
    report = result.report
    assert data["report"] == report and data["method"] == "sls-output-feedback"
    nodes, realized = data["nodes"], report["pathways"]["realized"]
    assert sum(nodes["forward"]) == realized["forward"]
    assert sum(nodes["predictive"]) == realized["predictive"]
    assert sum(nodes["communicative_in"]) == realized["communicative"]
    assert sum(nodes["sharing_in"]) == realized["sensor_sharing"] > 0
    assert nodes["cells"] == report["memory"]["per_node"]
    assert [v for v, s in enumerate(nodes["sensors"]) if s] == report["measurement"]["sensed_nodes"]


def test_sensor_sharing_links_are_apart_from_beta_links(even_page):
    result, page = even_page
    data = embedded(page)
    links, n = data["links"], data["n_states"]
    ifp, sharing = np.array(links["ifp"]), np.array(links["sharing"])
    assert np.all(ifp != sharing)                          # each network link carries beta or y, never both
    assert int(ifp.sum()) == result.report["pathways"]["links"]["beta"]   # one state per node: a link per pair
    for carried, is_y in zip(links["states"], sharing):
        assert all((s >= n) == bool(is_y) for s in carried)  # y_q is signal n + q
    pairs = list(zip(links["source"], links["target"]))
    both = {p for p, y in zip(pairs, sharing) if y} & {p for p, y in zip(pairs, sharing) if not y}
    assert both                                             # a pair sharing beta and y shows two links
    classes = data["edge_classes"]
    graph = result.compiled.graph
    assert sum(classes.values()) == graph.n_edges
    y_link = (graph.kind == BlockKind.LINK) & (graph.role == Role.Y_LINK)
    assert classes["sensor_sharing"] == int(np.count_nonzero(y_link[graph.src] | y_link[graph.dst]))
    assert classes["communicative_ifp"] == result.report["edges"]["by_class"]["communicative_ifp"]
    # the static summary (readable without scripts) names the sensor-sharing row
    assert f"<th>sensor sharing</th><td>{result.report['pathways']['allowed']['sensor_sharing']}</td>" in page


def test_every_kept_gain_is_listed_with_its_signal(even_page):
    result, page = even_page
    data = embedded(page)
    gains, n = data["gains"], data["n_states"]
    assert len(gains["letter"]) == result.compiled.gains_kept
    assert set(gains["letter"]) == {"R", "M", "N", "L"}
    sources = np.cumsum(gains["source_step"])   # written as steps from the entry before (viewer/data.py)
    for letter, source in zip(gains["letter"], sources):
        assert (source >= n) == (letter in "NL")           # N, L read y; R, M read beta
    assert gains["start"][-1] == len(gains["letter"])


def test_html_for_graph_of_an_output_feedback_graph_is_the_same_page(even_page):
    result, page = even_page
    again = html_for_graph(result.compiled.graph, result.report, result.maps.plant.name)
    assert again == page


def test_sensing_elements_stay_inside_their_node(tmp_path):
    # with a sensing delay s each y_q reaches its own node through a latency-s element: memory, not a link
    spec = load_spec(example_path("paper_ring")).with_overrides(quiet=True, locality=4, horizon=4, sense_delay=1)
    result = run(spec.with_overrides(feedback="output", sensed="all"))
    data = embedded(result.html())
    links = data["links"]
    assert all(a != b for a, b in zip(links["source"], links["target"]))
    assert sum(links["sharing"]) == result.report["pathways"]["realized"]["sensor_sharing"]
    assert data["nodes"]["cells"] == result.report["memory"]["per_node"]
    # a node's own y arrives s = 1 step late: its memory patch starts there
    patch = data["patch"]
    n = data["n_states"]
    own_y = [lat for v, src, lat in zip(patch["node"], patch["source"], patch["latency"])
             if src >= n and data["sensor_node"][src - n] == v]
    assert own_y and set(own_y) == {1}


def test_to_html_of_a_compiled_output_feedback_controller(even_page):
    from mesocircuit.viewer import to_html

    result, page = even_page
    data = embedded(to_html(result.compiled))
    assert data["method"] == "sls-output-feedback" and data["report"]["pathways"] == result.report["pathways"]
    assert data["links"] == embedded(page)["links"]
