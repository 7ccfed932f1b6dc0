"""analyze(): every pass in one report, serializable to deterministic JSON."""

import json

from mesocircuit.analysis import analyze
from mesocircuit.compiler import compile_maps
from mesocircuit.synthesis import synthesize


def test_report_dict_has_the_documented_keys_and_is_json(paper_compiled):
    d = analyze(paper_compiled.graph, paper_compiled.maps).to_dict()
    assert d["pathways"]["allowed"] == {"communicative_ifp": 32, "forward": 4, "predictive_ifp": 8}
    assert d["pathways"]["realized"] == d["pathways"]["allowed"]
    assert d["pathways"]["ratio"] == {"allowed": 10.0, "realized": 10.0}
    mem = d["memory"]
    assert mem["total"] == mem["cells_total"] + mem["link_elements"] == sum(mem["per_node"]) + 16
    assert mem["redundancy"] == [5] * 8
    assert d["causality"] == {"ok": True, "violations": [], "n_loops": 0, "n_unavailable": 0,
                              "n_lag_mismatch": 0}
    assert d["realization"]["max_error"] < 1e-9
    # every block is counted once, under its kind; every edge once, under its class
    assert d["graph"]["blocks"]["SENSOR"] == 8
    assert sum(d["graph"]["blocks"].values()) == paper_compiled.graph.n_blocks
    assert sum(d["graph"]["edges"].values()) == paper_compiled.graph.n_edges
    assert json.loads(json.dumps(d, allow_nan=False)) == d


def test_report_is_deterministic(paper_compiled, lqr_compiled):
    """A second synthesis and compilation of the same problem (new objects, nothing shared with the
    fixtures) gives the same report, key order included."""
    for compiled in (paper_compiled, lqr_compiled):
        again = compile_maps(synthesize(compiled.maps.plant, compiled.maps.problem))
        assert again.graph is not compiled.graph
        first = json.dumps(analyze(compiled.graph, compiled.maps).to_dict())
        assert first == json.dumps(analyze(again.graph, again.maps).to_dict())
        assert list(json.loads(first)) == sorted(json.loads(first))


# the report entries only the closed-loop maps can give (constraint supports, designed responses)
MAP_DEPENDENT = (("pathways", "allowed"), ("pathways", "ratio", "allowed"), ("pathways", "links", "allowed"),
                 ("pathways", "sensor_sharing", "allowed"),
                 ("realization", "max_error"), ("realization", "steps"), ("realization", "columns_checked"))


def _entry(d, path):
    for key in path:
        d = d[key]
    return d


def _without(d, paths):
    d = json.loads(json.dumps(d))
    for path in paths:
        *parents, last = path
        del _entry(d, parents)[last]
    return d


def test_a_graph_read_back_from_json_reports_the_same_minus_the_map_dependent_parts(paper_compiled, tmp_path):
    from mesocircuit.graph.export_json import read_graph_json, write_graph_json

    full = analyze(paper_compiled.graph, paper_compiled.maps).to_dict()
    back = analyze(read_graph_json(write_graph_json(paper_compiled.graph, tmp_path / "g.json"))).to_dict()
    assert _without(back, MAP_DEPENDENT) == _without(full, MAP_DEPENDENT)
    for path in MAP_DEPENDENT:
        # reported as unavailable (None / JSON null), never as a zero count
        assert _entry(full, path) is not None, path
        assert _entry(back, path) is None, path
