"""Headless Chromium for the browser tests (the viewer's and the documentation site's): Debian's chromium
and chromedriver (or MESOCIRCUIT_CHROMIUM / MESOCIRCUIT_CHROMEDRIVER), offline, with the console log kept."""

import os
import shutil
from pathlib import Path

import pytest

CHROMIUM = os.environ.get("MESOCIRCUIT_CHROMIUM", "/usr/bin/chromium")
CHROMEDRIVER = os.environ.get("MESOCIRCUIT_CHROMEDRIVER", "/usr/bin/chromedriver")


def headless_chromium(window: str):
    """A selenium Chrome driver at `window` ("W,H"); fails the test, saying what to install, without one."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    for path in (CHROMIUM, CHROMEDRIVER):
        if not (Path(path).exists() or shutil.which(path)):
            pytest.fail(f"{path} not found: the browser test needs Debian's chromium and chromium-driver "
                        f"('apt-get install chromium chromium-driver'; .ci/run does it)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    # no background networking: the pages must work offline, and this machine's network is closed
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                f"--window-size={window}"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
