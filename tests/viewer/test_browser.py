"""The viewer in a real browser (headless Chromium through selenium): the paper ring's page loads with
no console error, publishes the report's counts, and shows node 3's panel with the report's memory.
Run by `make test-browser` (.ci/run installs Debian's chromium and chromium-driver when missing);
`make test` deselects it (marker `browser`)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from _browser import headless_chromium

pytestmark = pytest.mark.browser

SCREENSHOT = Path("out/viewer/paper_ring_node3.png")


@pytest.fixture(scope="module")
def browser():
    driver = headless_chromium("1500,1500")
    yield driver
    driver.quit()


def _load(driver, path: Path) -> float:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    start = time.perf_counter()
    driver.get(path.resolve().as_uri())
    WebDriverWait(driver, 60).until(
        lambda d: d.find_element(By.ID, "mesocircuit").get_attribute("data-ready") == "1")
    return time.perf_counter() - start


def _jump(driver, node: int):
    from selenium.webdriver.common.by import By

    box = driver.find_element(By.ID, "mc-jump-input")
    box.clear()
    box.send_keys(str(node))
    driver.find_element(By.ID, "mc-jump-go").click()
    return driver.find_element(By.ID, "mc-panel")


def _errors(driver) -> list:
    return [entry for entry in driver.get_log("browser") if entry["level"] in ("SEVERE", "ERROR")]


def test_paper_ring_in_chromium(browser, paper_ring_page, tmp_path):
    from selenium.webdriver.common.by import By

    result, page = paper_ring_page
    path = tmp_path / "ring.html"
    path.write_text(page, encoding="utf-8")
    _load(browser, path)
    root = browser.find_element(By.ID, "mesocircuit")
    realized = result.report["pathways"]["realized"]
    assert root.get_attribute("data-nodes") == str(result.report["plant"]["nodes"])
    assert root.get_attribute("data-forward") == str(realized["forward"])
    assert root.get_attribute("data-predictive") == str(realized["predictive_ifp"])
    assert root.get_attribute("data-communicative") == str(realized["communicative_ifp"])
    panel = _jump(browser, 3)
    assert panel.get_attribute("data-node") == "3"
    assert panel.get_attribute("data-memory-cells") == str(result.report["memory"]["per_node"][3])
    assert "x\u03023(t) =" in browser.find_element(By.ID, "mc-equations").text  # its x-hat equation
    # an out-of-range jump says so and keeps the selection
    _jump(browser, 99)
    assert "no node 99" in browser.find_element(By.ID, "mc-jump-msg").text
    assert browser.find_element(By.ID, "mc-panel").get_attribute("data-node") == "3"
    assert _errors(browser) == []
    SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
    _jump(browser, 3)
    time.sleep(0.3)
    browser.save_screenshot(str(SCREENSHOT))
    assert SCREENSHOT.stat().st_size > 10_000


def test_thousand_node_ring_in_chromium(browser, tmp_path):
    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.synthesis import SynthesisProblem, ring, synthesize
    from mesocircuit.viewer import to_html

    maps = synthesize(ring(1000), SynthesisProblem(horizon=20, locality=2, comm_speed=1.0))
    page = to_html(compile_maps(maps))
    path = tmp_path / "ring1000.html"
    path.write_text(page, encoding="utf-8")
    seconds = _load(browser, path)
    size_mb = path.stat().st_size / 1e6
    print(f"\nviewer benchmark: 1000-node ring, {size_mb:.2f} MB, load to ready {seconds:.2f} s")
    panel = _jump(browser, 500)
    assert panel.get_attribute("data-node") == "500"
    assert _errors(browser) == []


@pytest.fixture(scope="module")
def swing_page():
    from mesocircuit.examples import example_path
    from mesocircuit.spec.parse import load_spec

    from tests.viewer.conftest import page_for

    return page_for(load_spec(example_path("swing_grid.toml")).with_overrides(quiet=True))


_TEXT_PX = """return Array.from(document.querySelectorAll('#mc-circuit-svg text')).map(function (t) {
  return t.getScreenCTM().a * parseFloat(getComputedStyle(t).fontSize); });"""


def test_swing_node_circuit_is_legible_and_pans_and_zooms(browser, swing_page, tmp_path):
    # issue 24: the circuit panel was unreadably small at the default zoom and could not be zoomed
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.actions.wheel_input import ScrollOrigin
    from selenium.webdriver.common.by import By

    result, page = swing_page
    path = tmp_path / "swing.html"
    path.write_text(page, encoding="utf-8")
    _load(browser, path)
    panel = _jump(browser, 7)   # the jump box selects a node as a click on it does (both call select)
    assert panel.get_attribute("data-node") == "7"
    svg = browser.find_element(By.ID, "mc-circuit-svg")
    assert svg.find_elements(By.CSS_SELECTOR, "g.mc-block") and svg.find_elements(By.CSS_SELECTOR, "line")
    sizes = browser.execute_script(_TEXT_PX)
    assert sizes and min(sizes) >= 10, f"circuit text at the default zoom is {min(sizes):.1f} px"
    shot = tmp_path / "swing_node7.png"   # the default view, as a user first sees it
    browser.save_screenshot(str(shot))
    print(f"\nscreenshot of the swing example's node 7 at the default zoom: {shot}")
    assert shot.stat().st_size > 10_000
    # one box per (delay line, summer): node 7's gains are all in the boxes' tooltips
    gains = browser.execute_script("return Array.from(document.querySelectorAll('#mc-circuit-svg g.gain title'))"
                                   ".map(function (t) { return t.textContent.split('\\n').length; });")
    assert sum(gains) == int(np.count_nonzero(_gains_at(result.compiled.graph, 7)))
    def view():
        return tuple(browser.execute_script("var s = document.getElementById('mc-circuit-svg');"
                                            "return [s.getAttribute('viewBox'), s.getAttribute('data-zoom')];"))

    before = view()
    ActionChains(browser).scroll_from_origin(ScrollOrigin.from_element(svg), 0, 300).perform()
    time.sleep(0.2)
    after = view()
    assert after[0] != before[0] and float(after[1]) < float(before[1])   # wheel down: zoomed out
    ActionChains(browser).move_to_element(svg).click_and_hold().move_by_offset(-80, -40).release().perform()
    assert view()[0] != after[0] and view()[1] == after[1]   # panned, same zoom
    assert _errors(browser) == []


def _gains_at(graph, node):
    from mesocircuit.graph.kinds import kind_is

    return kind_is(graph.kind, "value", "gain") & (graph.node == node) & (graph.value != 0)
