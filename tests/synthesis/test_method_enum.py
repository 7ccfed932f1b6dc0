"""`SynthesisProblem.method` is a `Method` (mesocircuit/core/methods.py) whatever it was given as, so that every
layer compares members, never strings; being a str enum, it is written exactly as before: the report
JSON, the graph JSON and the reprs keep "sls", "mdesign", "lqr"."""

from __future__ import annotations

import json

import pytest

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Method
from mesocircuit.synthesis import SynthesisProblem


@pytest.mark.parametrize("given", ["lqr", "mdesign", "sls", Method.SLS])
def test_the_method_is_a_member_however_it_is_given(given):
    problem = SynthesisProblem(method=given)
    assert type(problem.method) is Method and problem.method == Method(given)
    assert type(problem.replace(method="lqr").method) is Method


def test_an_unknown_method_is_refused_with_the_choices():
    with pytest.raises(InputError, match="method 'SLS' is unknown; choose one of lqr, mdesign, sls"):
        SynthesisProblem(method="SLS")


def test_files_and_reprs_keep_the_method_strings(paper_spec):
    from mesocircuit.graph.export_json import graph_to_json
    from mesocircuit.pipeline import report_json, run

    result = run(paper_spec.with_overrides(method="mdesign"))
    assert type(result.maps.method) is Method
    assert b'"method": "mdesign"' in report_json(result)
    assert json.loads(json.dumps(graph_to_json(result.compiled.graph)))["meta"]["method"] == "mdesign"
    assert repr(result.maps.problem).startswith("SynthesisProblem('mdesign', horizon=20")
