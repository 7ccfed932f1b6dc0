"""The report of an approximately localized design says what its checks compare: executing the graph
reproduces the designed controller's response (its maps carry Delta, off the exact recursion), and the
implemented loop's D_k are approximate localization's Delta, not only gains a tolerance dropped. An exact
design's report keeps its words."""

import pytest

from mesocircuit import example_path
from mesocircuit.cli_report import format_report
from mesocircuit.pipeline import run
from mesocircuit.spec import load_spec


@pytest.fixture(scope="module")
def reports():
    spec = load_spec(example_path("paper_ring"))
    approx = run(spec.with_values({"locality": "1", "approx_locality": "10"}))
    return approx, run(spec)


def test_an_approximate_design_says_its_check_compares_the_controllers_response(reports):
    approx, exact = reports
    text = format_report(approx)
    assert "reproduces the designed controller's response (the maps carry Delta; approximate localization) " \
           "up to T" in text
    assert "reproduces the maps" not in text
    note = approx.report["health"]["note"]
    assert note.startswith("the loop's D_k carry approximate localization's Delta (nonzero at k = 1, ")
    assert "violate feasibility" not in note and "violate feasibility" not in text
    # the tolerance still says what it dropped, and the companion's account stays
    assert f"{approx.report['compile']['gains_dropped']} gains dropped by the tolerance" in note
    assert "companion of psi's history" in note
    exact_text = format_report(exact)
    assert "executing the graph reproduces the maps up to T" in exact_text
    assert "approximate localization" not in exact_text
