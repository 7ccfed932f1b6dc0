"""Shared pieces of the experiment tests: the ablation of the paper ring (the ring itself, solved
and compiled once per session, comes from tests/conftest.py)."""

import pytest


@pytest.fixture(scope="session")
def paper_ablation(paper_compiled):
    from mesocircuit.experiments import ablate

    return ablate(paper_compiled)
