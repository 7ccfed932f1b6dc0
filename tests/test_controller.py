"""compile_spec (mesocircuit/spec/controller.py) is how every entry point builds a spec's controller: the
Python run, the command line's compile and codegen, and the sweeps get the same graph from the same
spec, with the spec's realization and compile tolerance (a caller that dropped either would build a
different graph)."""

from __future__ import annotations

import json

import pytest

from mesocircuit.analysis import memory
from mesocircuit.cli import main
from mesocircuit.spec.controller import compile_spec
from mesocircuit.graph.export_json import graph_to_json

# a realization other than the default and a tolerance that drops gains: both must reach the compiler
TOL = 1e-6


@pytest.fixture(scope="module")
def wires_spec(paper_spec):
    return paper_spec.with_overrides(realization="wires", tol=TOL)


@pytest.fixture(scope="module")
def built(wires_spec):
    return compile_spec(wires_spec)


def _as_json(graph) -> dict:
    return json.loads(json.dumps(graph_to_json(graph)))


def test_the_spec_realization_and_tolerance_reach_the_compiler(built, paper_spec):
    assert built.compiled.realization == "wires" and built.compiled.tol == TOL
    assert built.compiled.gains_dropped > 0   # the tolerance changes the graph, so the checks below can tell
    default = compile_spec(paper_spec)
    assert default.compiled.realization == "patch" and _as_json(default.graph) != _as_json(built.graph)
    assert built.size is not None and built.size.support_entries >= built.compiled.gains_kept


def test_run_builds_the_same_controller(built, wires_spec):
    from mesocircuit.pipeline import run

    result = run(wires_spec)
    assert _as_json(result.compiled.graph) == _as_json(built.graph)
    assert result.report["compile"]["gains_dropped"] == built.compiled.gains_dropped


def test_the_command_line_compile_and_codegen_build_the_same_controller(built, tmp_path, capsys):
    from mesocircuit.ccode import codegen

    flags = ["paper_ring", "--realization", "wires", "--tol", str(TOL), "--quiet"]
    graph_file = tmp_path / "g.json"
    assert main(["compile", *flags, "--graph-json", str(graph_file)]) == 0
    assert json.loads(graph_file.read_text()) == _as_json(built.graph)
    assert main(["codegen", *flags, "--out", str(tmp_path / "cli")]) == 0
    codegen(built.compiled, tmp_path / "api")
    cli_files = sorted(p.relative_to(tmp_path / "cli") for p in (tmp_path / "cli").rglob("*") if p.is_file())
    api_files = sorted(p.relative_to(tmp_path / "api") for p in (tmp_path / "api").rglob("*") if p.is_file())
    assert cli_files == api_files and cli_files
    for rel in cli_files:
        assert (tmp_path / "cli" / rel).read_bytes() == (tmp_path / "api" / rel).read_bytes(), rel
    capsys.readouterr()


def test_a_sweep_counts_the_controller_of_the_spec(built, wires_spec, paper_spec):
    from mesocircuit.experiments.sweeps import sweep

    row = sweep(wires_spec, points=[{"locality": 2}], workers=1, progress=False).rows[0]
    assert row["feasible"]
    assert row["memory_total"] == memory(built.graph).total
    # the realization matters to this column (the patch keeps its delay lines at the reader)
    assert memory(compile_spec(paper_spec.with_overrides(tol=TOL)).graph).total != row["memory_total"]


def test_given_maps_are_compiled_again_without_a_second_synthesis(built, wires_spec):
    again = compile_spec(wires_spec, maps=built.maps, tol=0.0)
    assert again.maps is built.maps and again.size is None
    assert again.compiled.tol == 0.0 and again.compiled.realization == "wires"
    # the same candidate gains, more of them kept (only exact zeros are dropped at tol 0)
    candidates = built.compiled.gains_kept + built.compiled.gains_dropped
    assert again.compiled.gains_kept + again.compiled.gains_dropped == candidates
    assert again.compiled.gains_kept > built.compiled.gains_kept


def test_another_method_gets_its_own_realization(wires_spec):
    lqr = compile_spec(wires_spec, problem=wires_spec.problem.replace(method="lqr"))
    assert lqr.maps.method == "lqr" and lqr.compiled.realization == "lqr"


def test_a_non_spec_is_refused_with_what_to_pass():
    with pytest.raises(TypeError, match="compile_spec needs a Spec"):
        compile_spec("paper_ring.toml")
