"""The built documentation site in a real browser (headless Chromium through selenium): the index,
one executed tutorial and one API page render, and the offline search finds `compile_maps`.

Run by `make test-browser`, which builds the site first (`make docs`), so in CI nothing here is
skipped; run alone, it skips with the reason when docs/_build/html has not been built.
`make test` deselects it (marker `browser`). MESOCIRCUIT_DOCS_HTML points it at another build."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from _browser import headless_chromium

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[1]
SITE = Path(os.environ.get("MESOCIRCUIT_DOCS_HTML", ROOT / "docs" / "_build" / "html"))


@pytest.fixture(scope="module")
def browser():
    if not (SITE / "index.html").is_file():
        pytest.skip(f"the documentation site is not built ({SITE / 'index.html'} is missing): run `make docs` "
                    f"(`make test-browser` does it first)")
    driver = headless_chromium("1400,1000")
    yield driver
    driver.quit()


def _open(driver, page: str, query: str = ""):
    from selenium.webdriver.support.ui import WebDriverWait

    path = SITE / page
    assert path.is_file(), f"{path} was not built"
    driver.get(path.resolve().as_uri() + query)
    WebDriverWait(driver, 30).until(lambda d: d.execute_script("return document.readyState") == "complete")


def _text(driver, css: str) -> str:
    from selenium.webdriver.common.by import By

    return driver.find_element(By.CSS_SELECTOR, css).text


def _script_errors(driver) -> list:
    # a page's own scripts must not fail; a file:// page may not fetch() its siblings (the search's
    # page summaries), which Chromium logs as a network error: that is not a script error
    return [e for e in driver.get_log("browser") if e["level"] == "SEVERE"
            and "Failed to load resource" not in e["message"] and "file://" not in e["message"].split(" ")[0]]


def test_the_index_renders(browser):
    _open(browser, "index.html")
    assert "mesocircuit" in browser.title
    body = _text(browser, "article")
    assert "internal feedback" in body.lower() and "Getting started" in body
    sidebar = _text(browser, ".sidebar-tree")
    for entry in ("User guide", "Conventions", "Tutorials", "API reference"):
        assert entry in sidebar, sidebar
    assert not _script_errors(browser)


def test_an_executed_tutorial_shows_its_outputs(browser):
    from selenium.webdriver.common.by import By

    _open(browser, "tutorials/paper-claim.html")
    assert _text(browser, "article h1").startswith("The paper")
    outputs = [e.text for e in browser.find_elements(By.CSS_SELECTOR, ".cell_output")]
    assert outputs, "no cell output: the tutorial was not executed"
    assert any(o.startswith("Result(ring8 sls T=20") for o in outputs), outputs[:3]
    assert any("sum = 32" in o for o in outputs), outputs
    assert not _script_errors(browser)


def test_an_api_page_renders_the_docstring(browser):
    _open(browser, "generated/mesocircuit.compile_maps.html")
    signature = _text(browser, "dl.py.function dt")
    assert "compile_maps" in signature and "tol" in signature, signature
    import mesocircuit

    summary = " ".join(mesocircuit.compile_maps.__doc__.strip().split("\n\n")[0].split())
    summary = summary.replace("`", "")  # the docstring's own summary, as rendered (roles become plain text)
    assert summary[:60] in " ".join(_text(browser, "article").split()), summary
    assert not _script_errors(browser)


def test_the_offline_search_finds_compile_maps(browser):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    _open(browser, "search.html", "?q=compile_maps")
    WebDriverWait(browser, 30).until(
        lambda d: d.find_elements(By.CSS_SELECTOR, "#search-results ul.search li a"))
    links = [a.get_attribute("href") for a in browser.find_elements(By.CSS_SELECTOR, "#search-results ul.search li a")]
    assert any(href.endswith("generated/mesocircuit.compile_maps.html") or "mesocircuit.compile_maps.html#" in href
               for href in links), links
