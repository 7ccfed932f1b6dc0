"""The viewer's first screen on a user's plant (issue 31), in headless Chromium: a node is shown at once (the
most connected actuated one, or the one `#node=N` names) and the body says which; node labels are at least
11 px on screen and none is clipped by or overlaps a node's circle; in a multi-state circuit every delay
line names its state. On a chain, a grid, the paper's ring and the swing grid. Marker `browser`."""

from __future__ import annotations

import json
import re
import time

import numpy as np
import pytest

from test_browser import SCREENSHOT, _errors, _load, browser  # noqa: F401 - the shared Chromium fixture
from tests.viewer.conftest import page_for

pytestmark = pytest.mark.browser

PLANTS = ("chain", "grid", "ring", "swing_grid")


def _spec(name):
    from mesocircuit.examples import example_path
    from mesocircuit.spec import load_spec

    base = load_spec(example_path("paper_ring.toml")).with_overrides(quiet=True)
    if name == "chain":
        return base.with_overrides(kind="chain", nodes=8, actuated=[0, 2, 4, 6], locality=2, horizon=10)
    if name == "grid":
        return base.with_overrides(kind="grid", rows=3, cols=4, actuated="all", locality=1, horizon=8)
    if name == "ring":
        return base
    return load_spec(example_path("swing_grid.toml")).with_overrides(quiet=True)


@pytest.fixture(scope="module", params=PLANTS)
def plant_page(request, tmp_path_factory):
    result, page = page_for(_spec(request.param))
    path = tmp_path_factory.mktemp(request.param) / f"{request.param}.html"
    path.write_text(page, encoding="utf-8")
    return request.param, result, path


def _summary(path):
    text = path.read_text(encoding="utf-8")
    return json.loads(re.search(r'<script id="mc-data" type="application/json">(.*?)</script>', text, re.S).group(1))


def _most_connected_actuated(summary) -> int:
    links = summary["links"]
    degree = np.bincount(np.r_[links["source"], links["target"]], minlength=summary["n_nodes"])
    actuated = np.flatnonzero(summary["nodes"]["actuated"])
    return int(actuated[np.argmax(degree[actuated])])


_LABELS = """var cy = window.mesocircuitViewer.net, out = [];
cy.nodes().forEach(function (n) {
  var bb = n.renderedBoundingBox({ includeNodes: false, includeEdges: false, includeLabels: true });
  out.push({ id: n.id(), label: n.data('label'), font: parseFloat(n.renderedStyle('font-size')),
             x: n.renderedPosition('x'), y: n.renderedPosition('y'), r: n.renderedWidth() / 2,
             box: [bb.x1, bb.y1, bb.x2, bb.y2] });
});
return out;"""


def _circle_meets_box(x, y, r, box) -> bool:
    dx = max(box[0] - x, 0.0, x - box[2])
    dy = max(box[1] - y, 0.0, y - box[3])
    return dx * dx + dy * dy < r * r - 0.5


def test_first_screen_shows_a_node_with_legible_unclipped_labels(browser, plant_page, tmp_path):  # noqa: F811
    from selenium.webdriver.common.by import By

    name, result, path = plant_page
    _load(browser, path)
    summary = _summary(path)
    expected = _most_connected_actuated(summary)
    body = browser.find_element(By.TAG_NAME, "body")
    assert body.get_attribute("data-selected-node") == str(expected)
    assert browser.find_element(By.ID, "mc-panel").get_attribute("data-node") == str(expected)
    assert "no node selected" not in browser.find_element(By.ID, "mc-node-title").text
    labels = browser.execute_script(_LABELS)
    assert len(labels) == summary["n_nodes"]
    small = [(lb["label"], lb["font"]) for lb in labels if lb["font"] < 11]
    assert not small, f"{name}: labels under 11 px: {small[:5]}"
    for lb in labels:
        for other in labels:
            assert not _circle_meets_box(other["x"], other["y"], other["r"], lb["box"]), (
                f"{name}: label {lb['label']!r} meets the circle of node {other['id']}")
    if summary["n_states"] != summary["n_nodes"]:   # multi-state: every delay line names its state
        heads = browser.execute_script(
            "return Array.from(document.querySelectorAll('#mc-circuit-svg g.link text, #mc-circuit-svg g.summer text'))"
            ".map(function (t) { return t.textContent; });")
        assert heads and len(heads) == len(set(heads)), f"{name}: delay lines read alike: {heads}"
    shot = SCREENSHOT.parent / f"first_screen_{name}.png"
    shot.parent.mkdir(parents=True, exist_ok=True)
    browser.save_screenshot(str(shot))
    assert _errors(browser) == []


def test_the_address_picks_the_node(browser, plant_page):  # noqa: F811
    from selenium.webdriver.common.by import By

    name, result, path = plant_page
    node = result.spec.plant.n_nodes - 1
    browser.get(path.resolve().as_uri() + f"#node={node}")
    for _ in range(100):
        if browser.find_element(By.TAG_NAME, "body").get_attribute("data-selected-node") == str(node):
            break
        time.sleep(0.1)
    assert browser.find_element(By.TAG_NAME, "body").get_attribute("data-selected-node") == str(node)
    assert browser.find_element(By.ID, "mc-panel").get_attribute("data-node") == str(node)
