"""The output-feedback viewer in a real browser (headless Chromium, as tests/viewer/test_browser.py): the
paper ring sensed at the even nodes loads with no console error, publishes its four realized counts, and a
node's panel shows its beta and u equations, its sensors, its memory and every gain of its circuit. Run by
`make test-browser` (marker `browser`)."""

from __future__ import annotations

import numpy as np
import pytest

from test_browser import _errors, _jump, _load, browser  # noqa: F401 - the shared Chromium fixture

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def even_page():
    from mesocircuit.examples import example_path
    from mesocircuit.pipeline import run
    from mesocircuit.spec import load_spec

    spec = load_spec(example_path("paper_ring")).with_overrides(quiet=True, locality=3)
    result = run(spec.with_overrides(feedback="output", sensed="even"))
    return result, result.html()


def test_output_feedback_ring_in_chromium(browser, even_page, tmp_path):  # noqa: F811
    from selenium.webdriver.common.by import By

    result, page = even_page
    path = tmp_path / "even.html"
    path.write_text(page, encoding="utf-8")
    _load(browser, path)
    root = browser.find_element(By.ID, "mesocircuit")
    realized = result.report["pathways"]["realized"]
    for attr, key in (("data-forward", "forward"), ("data-predictive", "predictive"),
                      ("data-communicative", "communicative"), ("data-sensor-sharing", "sensor_sharing")):
        assert root.get_attribute(attr) == str(realized[key]), attr
    panel = _jump(browser, 2)                       # node 2: state 2, sensor 1, actuator 1
    assert panel.get_attribute("data-node") == "2"
    assert panel.get_attribute("data-memory-cells") == str(result.report["memory"]["per_node"][2])
    equations = browser.find_element(By.ID, "mc-equations").text.splitlines()
    assert [line.split(" =")[0] for line in equations] == ["\u03b22(t)", "u1(t)"]
    assert "y1(t)" in equations[1] and "\u03b21(t\u22121)" in equations[0]   # L(0) on y1; R(2) on beta1
    counts = browser.find_element(By.ID, "mc-counts").text
    assert "sensors 1" in counts
    graph = result.compiled.graph
    at_node = (graph.node == 2) & (graph.value != 0) & np.isin(graph.role, [int(r) for r in _gain_roles()])
    tips = browser.execute_script("return Array.from(document.querySelectorAll('#mc-circuit-svg g.gain title'))"
                                  ".map(function (t) { return t.textContent.split('\\n').length; });")
    assert sum(tips) == int(np.count_nonzero(at_node))
    labels = browser.execute_script("return Array.from(document.querySelectorAll('#mc-circuit-svg text'))"
                                    ".map(function (t) { return t.textContent; });")
    assert any(label.startswith("y0 from n0") for label in labels)     # a y line fed by a sensor-sharing link
    assert _errors(browser) == []


def _gain_roles():
    from mesocircuit.graph.ir import Role

    return (Role.R_GAIN, Role.M_GAIN, Role.N_GAIN, Role.L_GAIN)
