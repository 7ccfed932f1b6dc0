"""Shared, solved-once fixtures: the paper's ring (d = 2, c = 1, T = 20) in all three methods."""

import pytest

from mesocircuit.compiler import compile_maps
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize


@pytest.fixture(scope="session")
def paper_maps():
    return synthesize(ring(), SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=20))


@pytest.fixture(scope="session")
def paper_graph(paper_maps):
    return compile_maps(paper_maps).graph


@pytest.fixture(scope="session")
def mdesign_graph():
    maps = synthesize(ring(), SynthesisProblem(method="mdesign", locality=2, comm_speed=1, horizon=20))
    return compile_maps(maps).graph


@pytest.fixture(scope="session")
def lqr_graph():
    return compile_maps(synthesize(ring(), SynthesisProblem(method="lqr", horizon=20))).graph

