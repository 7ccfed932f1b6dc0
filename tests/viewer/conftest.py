"""Shared pieces of the viewer tests: the paper ring's page from the CLI's own pipeline."""

from __future__ import annotations

import pytest

from mesocircuit.pipeline import run
from mesocircuit.spec import load_spec
from mesocircuit.viewer import html_for_graph

PAPER_RING = "examples/paper_ring.toml"


def page_for(spec):
    result = run(spec)
    return result, html_for_graph(result.compiled.graph, result.report, result.spec.plant.name,
                                  analysis=result.analysis)


@pytest.fixture(scope="session")
def make_page():
    return page_for


@pytest.fixture(scope="session")
def paper_ring_spec():
    return load_spec(PAPER_RING).with_overrides(quiet=True)


@pytest.fixture(scope="session")
def paper_ring_page():
    return page_for(load_spec(PAPER_RING).with_overrides(quiet=True))
