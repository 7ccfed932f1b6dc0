"""The realization as a spec key and a flag: `synthesis.realization` reaches compile_maps through the
pipeline, the report names it only when it is not the default, a graph file records it only then
(so patch outputs stay what they were), and a realization the method does not have is refused."""

import json

import pytest

from mesocircuit.cli import main
from mesocircuit.cli_report import problem_line
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InputError
from mesocircuit.graph.export_json import graph_from_json, graph_to_json
from mesocircuit.spec import load_spec

from tests.conftest import PAPER_SPEC


def test_a_graph_file_records_a_non_default_realization_and_reads_it_back(paper_maps):
    patch = graph_to_json(compile_maps(paper_maps).graph)
    assert "realization" not in patch["meta"]          # patch: the file it always was
    wires = compile_maps(paper_maps, realization="wires").graph
    data = json.loads(json.dumps(graph_to_json(wires)))
    assert data["meta"]["realization"] == "wires"
    assert graph_from_json(data).provenance.realization == "wires"


def test_a_graph_file_with_an_unknown_realization_is_refused_naming_the_key(paper_maps):
    data = json.loads(json.dumps(graph_to_json(compile_maps(paper_maps, realization="broadcast").graph)))
    data["meta"]["realization"] = "smoke-signals"
    with pytest.raises(InputError, match="realization"):
        graph_from_json(data)


def test_the_spec_key_reaches_the_compiled_graph_and_the_report(tmp_path, capsys):
    spec = load_spec(PAPER_SPEC).with_overrides(realization="plant-model", horizon=6)
    assert spec.realization == "plant-model"
    assert load_spec(PAPER_SPEC).realization is None
    out = tmp_path / "r.json"
    code = main(["compile", str(PAPER_SPEC), "--horizon", "6", "--realization", "broadcast", "--quiet",
                 "--json", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "realization broadcast" in text.splitlines()[1]
    assert json.loads(out.read_text())["problem"]["realization"] == "broadcast"
    main(["compile", str(PAPER_SPEC), "--horizon", "6", "--quiet", "--json", str(out)])
    assert "realization" not in capsys.readouterr().out.splitlines()[1]
    assert "realization" not in json.loads(out.read_text())["problem"]


def test_a_realization_the_method_lacks_is_refused_at_the_key(capsys):
    assert main(["compile", str(PAPER_SPEC), "--method", "lqr", "--realization", "wires"]) == 2
    err = capsys.readouterr().err
    assert "synthesis.realization" in err and "--realization" in err and "lqr" in err
    with pytest.raises(InputError, match="synthesis.realization"):
        load_spec(PAPER_SPEC).with_overrides(method="mdesign", realization="patch")


def test_the_problem_line_names_only_a_non_default_realization():
    base = {"method": "sls", "horizon": 5, "locality": 2, "comm_speed": 1.0, "act_delay": 0, "fir": False}
    assert "realization" not in problem_line(base)
    assert problem_line({**base, "realization": "wires"}).endswith("realization wires")


def test_the_plant_models_allowed_counts_are_its_own_and_its_report_warns(paper_maps):
    from mesocircuit.analysis.pathways import count_pathways
    from mesocircuit.pipeline import run

    # the paper's ring (DESIGN.md section 8): M reads at the 4 actuated nodes, each from its 4 remote
    # sources within 2 hops (16 communicative pairs); A's neighbours give 16 pairs, 8 of them (an odd
    # node reading its neighbours) carry only x: sensor sharing; B acts at its own node (no efference copy)
    pm = count_pathways(compile_maps(paper_maps, realization="plant-model").graph, paper_maps)
    assert pm.allowed == {"forward": 4, "predictive_ifp": 8, "communicative_ifp": 16}
    assert pm.links["allowed"] - pm.allowed["communicative_ifp"] == 8
    assert pm.realized["communicative_ifp"] <= pm.allowed["communicative_ifp"]
    patch = count_pathways(compile_maps(paper_maps).graph, paper_maps)
    assert patch.allowed["communicative_ifp"] == 32
    result = run(load_spec(PAPER_SPEC).with_overrides(realization="plant-model", horizon=6, quiet=True))
    assert result.health.stable is False and "plant's own modes" in result.health.warning


def test_a_plant_model_b_gain_naming_an_actuator_the_plant_lacks_is_refused(paper_maps):
    from mesocircuit.graph.ir import Role

    data = json.loads(json.dumps(graph_to_json(compile_maps(paper_maps, realization="plant-model").graph)))
    back = graph_from_json(data)                 # a B gain's actuator in `k`, source -1: valid
    role_code = data["enums"]["role"].index("B_GAIN")
    b = data["blocks"]["role"].index(role_code)
    assert back.role[b] == Role.B_GAIN and back.source[b] == -1
    data["blocks"]["k"][b] = back.n_inputs       # one past the last actuator
    with pytest.raises(InputError, match="B gain.*actuator"):
        graph_from_json(data)


def test_the_viewer_shows_the_plant_models_predictions_at_every_node(paper_maps):
    from mesocircuit.analysis.pathways import count_pathways
    from mesocircuit.viewer.data import page_data

    graph = compile_maps(paper_maps, realization="plant-model").graph
    nodes = page_data(graph, {}, "ring8")["summary"]["nodes"]
    # no R gains: each node predicts with A x + B u, as the pathway count says (8 predicting nodes)
    assert sum(nodes["predictive"]) == count_pathways(graph).realized["predictive_ifp"] == 8
