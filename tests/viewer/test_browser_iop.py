"""The IOP viewer in a real browser (headless Chromium, as tests/viewer/test_browser.py): a 5-node chain's IOP page
loads with no console error, publishes its four realized counts, and node 2's panel shows its action's equation
(Y on y, Z on past u subtracted) and every Y and Z gain of its circuit. Run by `make test-browser` (marker
`browser`)."""

from __future__ import annotations

import numpy as np
import pytest

from test_browser import _errors, _jump, _load, browser  # noqa: F401 - the shared Chromium fixture

pytestmark = pytest.mark.browser


def test_iop_chain_in_chromium(browser, tmp_path):  # noqa: F811
    from selenium.webdriver.common.by import By

    from mesocircuit.graph.ir import Role
    from mesocircuit.pipeline import run
    from mesocircuit.spec.build import spec_from_options

    result = run(spec_from_options(kind="chain", nodes=5, spectral_radius=0.5, horizon=6, input_weight=1.0,
                                   feedback="output", parametrization="iop", quiet=True))
    path = tmp_path / "iop.html"
    path.write_text(result.html(), encoding="utf-8")
    _load(browser, path)
    root = browser.find_element(By.ID, "mesocircuit")
    realized = result.report["pathways"]["realized"]
    for attr, key in (("data-forward", "forward"), ("data-predictive", "predictive"),
                      ("data-communicative", "communicative"), ("data-sensor-sharing", "sensor_sharing")):
        assert root.get_attribute(attr) == str(realized[key]), attr
    panel = _jump(browser, 2)                       # node 2: state 2, sensor 2, actuator 1
    assert panel.get_attribute("data-memory-cells") == str(result.report["memory"]["per_node"][2])
    equations = browser.find_element(By.ID, "mc-equations").text.splitlines()
    assert [line.split(" =")[0] for line in equations] == ["u1(t)"]
    assert "y2(t)" in equations[0] and "u0(t\u22121)" in equations[0]   # Y(0) on its own y; Z(1) on node 0's u
    graph = result.compiled.graph
    at_node = (graph.node == 2) & (graph.value != 0) & np.isin(graph.role, (Role.L_GAIN, Role.Z_GAIN))
    tips = browser.execute_script("return Array.from(document.querySelectorAll('#mc-circuit-svg g.gain title'))"
                                  ".map(function (t) { return t.textContent.split('\\n').length; });")
    assert sum(tips) == int(np.count_nonzero(at_node))
    labels = browser.execute_script("return Array.from(document.querySelectorAll('#mc-circuit-svg text'))"
                                    ".map(function (t) { return t.textContent; });")
    assert any(label.startswith("u0 from n0") for label in labels)     # a u line fed by a communicative link
    assert _errors(browser) == []
