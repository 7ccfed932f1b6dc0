"""An unstable implemented loop is never a quiet success (issue 29): compile (state and output feedback),
compare, sweep and ablate give a WARNING whose advice was re-solved and checked, and mark the normalized
cost as not meaningful, in text and JSON."""

import pytest

from mesocircuit.analysis.health import numerical_health
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InputError, MesocircuitError
from mesocircuit.spec import spec_from_options
from mesocircuit.synthesis import synthesize

# the paper's ring with a horizon of 2: the truncation residual feeds back, rho > 1
SHORT = dict(kind="ring", horizon=2, locality=2, comm_speed=1, quiet=True)


def _each_remedy_is_what_it_claims(advice, spec, solve):
    """Re-solve every remedy independently of the advice code: its verdict is the compiled loop's."""
    assert advice["remedies"], "no remedy was tried"
    assert any(r["stable"] is True for r in advice["remedies"])
    for r in advice["remedies"]:
        problem = spec.problem.replace(**{r["parameter"]: r["value"]})
        try:
            health = solve(problem)
        except MesocircuitError:
            assert r["stable"] is None, r
            continue
        assert health.stable is r["stable"], r
        assert health.spectral_radius == pytest.approx(r["spectral_radius"], rel=1e-12, abs=1e-15)


def test_compile_warns_with_checked_advice_and_marks_the_normalized_cost():
    from mesocircuit.cli_report import format_report
    from mesocircuit.pipeline import run

    spec = spec_from_options(**SHORT)
    result = run(spec)
    h, cost = result.report["health"], result.report["cost"]
    assert h["stable"] is False and h["warning"]
    assert cost["normalized_meaningful"] is False and "not meaningful" in cost["normalized_note"]
    assert "lengthen the horizon" not in h["warning"] and "not checked" not in h["warning"]   # replaced
    _each_remedy_is_what_it_claims(h["advice"], spec, lambda p: numerical_health(
        compile_maps(synthesize(spec.plant, p), tol=spec.compile_tol).graph))
    text = format_report(result)
    assert "NOT MEANINGFUL" in text and "  WARNING    the implemented closed loop is NOT internally stable" in text
    assert "works: horizon T = 4" in text


def test_output_feedback_warns_as_state_feedback_does():
    """The health line used to be the only sign: no WARNING, no advice, the normalized cost unmarked."""
    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.pipeline import run
    from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

    spec = spec_from_options(kind="chain", nodes=6, horizon=3, locality=2, comm_speed=1, quiet=True)
    meas = measurement(spec.plant, "all", sigma_v=0.1)
    result = run(spec.with_overrides(feedback="output", sensed="all", measurement_noise=0.1))
    h, cost = result.report["health"], result.report["cost"]
    assert h["stable"] is False and "NOT internally stable" in h["warning"]
    assert cost["normalized_meaningful"] is False
    assert "\nWARNING: the implemented closed loop is NOT internally stable" in result.text
    assert "[NOT MEANINGFUL" in result.text and "works: horizon T = 6" in result.text
    _each_remedy_is_what_it_claims(h["advice"], spec, lambda p: numerical_health(compile_maps(
        synthesize_output_feedback(spec.plant, p, meas), tol=spec.compile_tol).graph))


def test_compare_sweep_and_ablate_say_so_too():
    from mesocircuit.experiments import ablate
    from mesocircuit.experiments.compare import compare
    from mesocircuit.experiments.sweeps import sweep

    spec = spec_from_options(**SHORT)
    comparison = compare(spec, realizations=("patch", "wires"))
    assert set(comparison.warnings) == {"patch", "wires"}
    assert comparison.to_dict()["warnings"]["patch"]["advice"]["working"]
    assert "  WARNING    patch, wires: the implemented closed loop is NOT internally stable" in comparison.table()

    result = sweep(spec, {"horizon": ["2", "20"]}, workers=1, progress=False)
    by_t = {row["horizon"]: row for row in result.rows}
    assert by_t[2]["stable"] is False and by_t[2]["normalized_meaningful"] is False
    assert by_t[20]["stable"] is True and by_t[20]["normalized_meaningful"] is True
    assert result.advice["point"] == {"horizon": 2} and result.advice["advice"]["working"]

    with pytest.raises(InputError, match=r"checked, each alone gives a stable implemented loop: horizon T = 4"):
        ablate(spec)
