"""Fixtures shared by every test folder, solved once per session: the paper's ring (DESIGN.md
section 3: 8 nodes, actuated at 0, 2, 4, 6; d = 2, c = 1, a = 0, T = 20, truncated) in all three
methods, as maps and as compiled controllers (graph + maps beside it)."""

import pytest

from mesocircuit.compiler import compile_maps
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

PAPER_PROBLEM = dict(method="sls", locality=2, comm_speed=1, act_delay=0, horizon=20, fir=False)


@pytest.fixture(scope="session")
def paper_maps():
    return synthesize(ring(), SynthesisProblem(**PAPER_PROBLEM))


@pytest.fixture(scope="session")
def paper_compiled(paper_maps):
    return compile_maps(paper_maps)


@pytest.fixture(scope="session")
def paper_graph(paper_compiled):
    return paper_compiled.graph


@pytest.fixture(scope="session")
def mdesign_compiled():
    return compile_maps(synthesize(ring(), SynthesisProblem(**dict(PAPER_PROBLEM, method="mdesign"))))


@pytest.fixture(scope="session")
def mdesign_graph(mdesign_compiled):
    return mdesign_compiled.graph


@pytest.fixture(scope="session")
def lqr_compiled():
    return compile_maps(synthesize(ring(), SynthesisProblem(method="lqr", horizon=20)))


@pytest.fixture(scope="session")
def lqr_graph(lqr_compiled):
    return lqr_compiled.graph
