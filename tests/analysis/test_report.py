"""analyze(): every pass in one report, serializable to deterministic JSON."""

import json

import numpy as np

from mesocircuit.analysis import analyze
from mesocircuit.realizations.compile import compile_maps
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


def test_text_report_shows_sensor_sharing_links_beside_the_ifps():
    """LQR's links carry sensed states (no internal feedback): every link read is sensor sharing, and
    the text report says so in the pathways table, allowed and realized, as the JSON counts them."""
    from mesocircuit.cli_report import format_report
    from mesocircuit.pipeline import run
    from mesocircuit.spec import spec_from_options

    result = run(spec_from_options(method="lqr", nodes=6, horizon=6, quiet=True))
    pw = result.report["pathways"]
    assert pw["realized"]["communicative_ifp"] == 0
    assert pw["sensor_sharing"] == {k: pw["links"][k] - pw[k]["communicative_ifp"] for k in ("allowed", "realized")}
    assert pw["sensor_sharing"]["realized"] > 0
    line = next(s for s in format_report(result).splitlines() if "sensor-sharing links" in s)
    assert line.split()[-2:] == [str(pw["sensor_sharing"]["allowed"]), str(pw["sensor_sharing"]["realized"])]


def test_text_report_warns_when_the_graph_misses_the_maps_by_more_than_the_price(paper_compiled):
    """A graph whose gains no longer implement the kept maps (one gain removed by hand) is flagged:
    the realization check's error exceeds what the tolerance promised."""
    import dataclasses

    from mesocircuit.analysis.health import numerical_health
    from mesocircuit.cli_report import format_report
    from mesocircuit.graph.edit import remove_blocks
    from mesocircuit.graph.ir import BlockKind
    from mesocircuit.pipeline import _report, run
    from mesocircuit.spec import load_spec
    from tests.conftest import PAPER_SPEC

    spec = load_spec(PAPER_SPEC)
    result = run(spec)
    assert result.report["realization"]["warning"] is None
    assert "WARNING" not in format_report(result)
    compiled = compile_maps(result.maps, tol=spec.compile_tol)
    gains = np.flatnonzero((compiled.graph.kind == BlockKind.GAIN) & (compiled.graph.value != 0))
    largest = gains[np.argmax(np.abs(compiled.graph.value[gains]))]
    graph = remove_blocks(compiled.graph, [int(largest)])
    report = _report(spec, result.maps, compiled, analyze(graph, compiled.maps), numerical_health(graph, compiled.maps))
    assert report["realization"]["max_error"] > 1e3 * report["compile"]["realization_error"]
    assert "misses the designed maps" in report["realization"]["warning"]
    # a non-optimal solver status reaches the text report too
    report["synthesis"]["status"] = "optimal_inaccurate"
    text = format_report(dataclasses.replace(result, report=report))
    assert "WARNING    executing the graph misses" in text and "optimal_inaccurate" in text


def _pathway_table(text: str) -> list:
    lines = text.splitlines()
    start = lines.index("  pathways                allowed   realized")
    return lines[start:start + 6]


def test_output_feedback_report_prints_the_state_feedback_pathway_table():
    """Issue 31 section 3 / issue 29: both text reports print one table of allowed / realized counts
    (analysis.report.pathway_table), same header, labels, columns, so two reports compare by eye; the
    output-feedback numbers are its own pathways'. Before: "pathways (allowed / realized):" and
    "forward              4 / 4" rows of another layout."""
    from mesocircuit.cli_report import format_report
    from mesocircuit.pipeline import run
    from mesocircuit.spec import spec_from_options

    spec = spec_from_options(nodes=6, horizon=6, locality=2, comm_speed=1, quiet=True)
    result = run(spec.with_overrides(feedback="output"))
    state, output = _pathway_table(format_report(run(spec))), _pathway_table(result.text)
    assert [line[:24] for line in output] == [line[:24] for line in state]
    assert [len(line) for line in output] == [len(line) for line in state] == [44] + [43] * 5
    paths = result.analysis.pathways
    rows = {line[:24].strip(): line[24:].split() for line in output[1:]}
    for label, key in (("forward", "forward"), ("predictive IFP", "predictive"),
                       ("communicative IFP", "communicative"), ("sensor-sharing links", "sensor_sharing")):
        assert rows[label] == [str(paths.allowed[key]), str(paths.realized[key])]
    ifp = paths.realized["predictive"] + paths.realized["communicative"]
    assert float(rows["IFP / forward"][1]) == round(ifp / paths.realized["forward"], 2)
