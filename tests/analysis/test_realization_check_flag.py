"""`realization` names a circuit everywhere (compile_maps, the spec key); the flag that runs the
realization check is `realization_check` in analyze() and run(). The old keyword still works for a
release, with a DeprecationWarning, and giving both is a TypeError."""

from __future__ import annotations

import pytest

import mesocircuit as mc


@pytest.fixture(scope="module")
def compiled():
    return mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml"))).compiled


def test_realization_check_runs_or_skips_the_check(compiled):
    assert mc.analyze(compiled.graph, compiled.maps, realization_check=False).realization is None
    checked = mc.analyze(compiled.graph, compiled.maps, realization_check=True).realization
    assert checked is not None and checked.max_error < 1e-8 * max(1.0, compiled.max_gain)


def test_the_old_keyword_warns_and_still_works(compiled):
    with pytest.warns(DeprecationWarning, match="realization_check"):
        report = mc.analyze(compiled.graph, compiled.maps, realization=False)
    assert report.realization is None
    with pytest.warns(DeprecationWarning, match="realization_check"):
        result = mc.run(mc.example_path("paper_ring.toml"), realization=False)
    assert result.analysis.realization is None


def test_both_names_is_a_type_error(compiled):
    with pytest.raises(TypeError, match="realization_check only"):
        mc.analyze(compiled.graph, compiled.maps, realization_check=True, realization=False)
