"""Shared pieces of the viewer tests: the paper ring's page from the CLI's own pipeline (the spec
is the session's, tests/conftest.py)."""

from __future__ import annotations

import pytest

from mesocircuit.pipeline import run
from mesocircuit.viewer import html_for_graph


def page_for(spec):
    result = run(spec)
    return result, html_for_graph(result.compiled.graph, result.report, result.spec.plant.name,
                                  analysis=result.analysis)


@pytest.fixture(scope="session")
def make_page():
    return page_for


@pytest.fixture(scope="session")
def paper_ring_spec(paper_spec):
    return paper_spec.with_overrides(quiet=True)


@pytest.fixture(scope="session")
def paper_ring_page(paper_ring_spec):
    return page_for(paper_ring_spec)
