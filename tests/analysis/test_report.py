"""analyze(): every pass in one report, serializable to deterministic JSON."""

import json

from mesocircuit.analysis import analyze


def test_report_dict_has_the_documented_keys_and_is_json(paper_graph):
    d = analyze(paper_graph).to_dict()
    assert d["pathways"]["allowed"] == {"communicative_ifp": 32, "forward": 4, "predictive_ifp": 8}
    assert d["pathways"]["realized"] == d["pathways"]["allowed"]
    assert d["pathways"]["ratio"] == {"allowed": 10.0, "realized": 10.0}
    mem = d["memory"]
    assert mem["total"] == mem["cells_total"] + mem["link_elements"] == sum(mem["per_node"]) + 16
    assert mem["redundancy"] == [5] * 8
    assert d["causality"] == {"ok": True, "violations": [], "n_loops": 0, "n_unavailable": 0,
                              "n_lag_mismatch": 0}
    assert d["realization"]["max_error"] < 1e-9
    assert d["graph"]["blocks"]["SENSOR"] == 8 and set(d["graph"]["edges"]) == {
        "FORWARD", "PREDICTIVE_IFP", "COMMUNICATIVE_IFP", "PLANT"}
    assert json.loads(json.dumps(d, allow_nan=False)) == d


def test_report_is_deterministic(paper_graph, lqr_graph):
    for graph in (paper_graph, lqr_graph):
        first = json.dumps(analyze(graph).to_dict())
        assert first == json.dumps(analyze(graph).to_dict())
        assert list(json.loads(first)) == sorted(json.loads(first))
