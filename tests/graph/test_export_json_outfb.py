"""The graph JSON of an output-feedback controller (DESIGN.md section 9): the paper's ring sensed at the even
nodes has exactly the beta and y links, with the latencies, that section 9's supports and section 4's
latency predict, its edge classes follow the rules (links carrying beta_j are communicative IFPs, links
carrying y_q sensor sharing on the forward path), and the file reads back to a graph that executes to the
same four maps."""

import json

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse import csgraph

from mesocircuit.analysis.outfb import check_outfb_realization, classify_outfb
from mesocircuit.examples import example_path
from mesocircuit.graph.export_json import graph_from_json, graph_to_json
from mesocircuit.pipeline import run
from mesocircuit.realizations.output_feedback import outfb_health
from mesocircuit.spec import load_spec

D = 3   # even nodes sensed: infeasible at d = 2, feasible at d = 3 (section 9)


@pytest.fixture(scope="module")
def even():
    spec = load_spec(example_path("paper_ring")).with_overrides(quiet=True, locality=D)
    result = run(spec.with_overrides(feedback="output", sensed="even"))
    doc = json.loads(json.dumps(graph_to_json(result.compiled.graph)))   # what a file holds
    return result, doc


def _column(doc, section, name):
    values = np.asarray(doc[section][name])
    if (section, name) in (("blocks", "kind"), ("blocks", "role"), ("edges", "intent")):
        enum = {"kind": "kind", "role": "role", "intent": "intent"}[name]
        return np.asarray(doc["enums"][enum], dtype=object)[values]
    return values


def _hops(doc):
    """Node-to-node hop distances of the plant's coupling graph (A's pattern between nodes), from the file."""
    meta = doc["meta"]
    node = np.asarray(meta["state_node"])
    a = meta["A"]
    adj = sp.csr_array((np.ones(len(a["row"])), (node[a["row"]], node[a["col"]])), shape=(meta["n_nodes"],) * 2)
    return csgraph.shortest_path(adj, unweighted=True, directed=False).astype(int)


def test_links_are_those_section_9_predicts(even):
    _, doc = even
    meta = doc["meta"]
    role, kind = _column(doc, "blocks", "role"), _column(doc, "blocks", "kind")
    node, source, value = (np.asarray(doc["blocks"][c]) for c in ("node", "source", "value"))
    state_node = np.asarray(meta["state_node"])
    hop = _hops(doc)
    assert meta["realization"] == "output-feedback" and meta["locality"] == D and meta["comm_speed"] == 1
    # each sensor's node, from the measurement summers y_q (role Y, index q)
    ys = np.flatnonzero(role == "Y")
    sensor_node = np.empty(ys.size, dtype=int)
    sensor_node[np.asarray(doc["blocks"]["index"])[ys]] = node[ys]
    assert sorted(sensor_node) == [0, 2, 4, 6]
    actuated = set(meta["actuator_node"])

    def links(which, origin):
        sel = np.flatnonzero((kind == "LINK") & (role == which))
        got = {(int(origin[source[b]]), int(node[b])): int(value[b]) for b in sel}
        assert len(got) == sel.size                     # one link per (source signal, reader node)
        return got

    beta, y = links("LINK", state_node), links("Y_LINK", sensor_node)
    nodes = range(meta["n_nodes"])
    # beta_j is read by R(k) / M(k) within r(k) = min(d, k) hops: every node within d hops of j
    assert set(beta) == {(j, i) for j in nodes for i in nodes if 1 <= hop[j, i] <= D}
    # y_q is read by N(k) within d hops and by L(k), timed like M(k+1), within d + 1 hops at the actuators
    assert set(y) == ({(s, i) for s in sensor_node for i in nodes if 1 <= hop[s, i] <= D}
                      | {(s, i) for s in sensor_node for i in actuated if hop[s, i] == D + 1})
    # section 4: lambda(h) = max(0, a + ceil(h / c) - 1) with a = 0, c = 1
    for (src, reader), latency in {**beta, **y}.items():
        assert latency == hop[src, reader] - 1


def test_edge_classes_follow_the_rules_and_the_passes_agree(even):
    result, doc = even
    role, kind = _column(doc, "blocks", "role"), _column(doc, "blocks", "kind")
    src, dst = np.asarray(doc["edges"]["src"]), np.asarray(doc["edges"]["dst"])
    intent = _column(doc, "edges", "intent")
    beta_link = (kind == "LINK") & (role == "LINK")
    y_link = (kind == "LINK") & (role == "Y_LINK")
    assert set(intent[beta_link[src] | beta_link[dst]]) == {"COMMUNICATIVE_IFP"}
    assert set(intent[y_link[src] | y_link[dst]]) == {"FORWARD"}          # sensor sharing: the forward path
    r_gain = role == "R_GAIN"
    assert set(intent[r_gain[src] | r_gain[dst]]) == {"PREDICTIVE_IFP"}
    n_gain_in = np.isin(role, ("N_GAIN", "L_GAIN", "M_GAIN"))
    assert set(intent[n_gain_in[dst] & ~y_link[src] & ~beta_link[src]]) <= {"FORWARD", "PREDICTIVE_IFP"}
    assert set(intent[(kind == "PLANT")[src] | (kind == "PLANT")[dst]]) == {"PLANT"}
    report = result.report
    assert int(y_link.sum()) == report["pathways"]["links"]["y"] == report["pathways"]["realized"]["sensor_sharing"]
    assert int(beta_link.sum()) == report["pathways"]["links"]["beta"]
    back = graph_from_json(doc)
    classes = classify_outfb(back)
    assert classes.mismatch.size == 0                                    # wiring and intents agree after reading
    assert {k.lower(): v for k, v in classes.counts.items()} == report["edges"]["by_class"]


def test_read_back_graph_executes_to_the_four_maps_and_has_the_same_health(even):
    result, doc = even
    back = graph_from_json(doc)
    graph = result.compiled.graph
    for col in ("kind", "node", "role", "value", "index", "source", "k", "lag", "src", "dst", "sign", "intent"):
        assert np.array_equal(getattr(back, col), getattr(graph, col)), col
    h2 = result.maps.h2_cost
    check = check_outfb_realization(back, result.maps)
    assert check.max_error <= 1e-8 * max(1.0, h2)
    assert min(check.error_R, check.error_M, check.error_N, check.error_L) >= 0
    assert outfb_health(back).spectral_radius == pytest.approx(result.report["health"]["spectral_radius"], rel=1e-12)
