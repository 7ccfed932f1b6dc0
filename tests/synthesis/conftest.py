"""Shared fixtures for the synthesis tests: the paper's problem (solved once per session in
tests/conftest.py) and the checks every returned solution must pass (feasible to 1e-8 of its
scale, nothing outside its support)."""

import numpy as np
import pytest
import scipy.sparse as sp

from _tolerance import scale

from mesocircuit.synthesis import SynthesisProblem

# the paper's ring problem (DESIGN.md section 3): d = 2, c = 1, a = 0, T = 20, truncated, Q = I, R_u = 1e-6 I
PAPER = dict(method="sls", locality=2, comm_speed=1, act_delay=0, horizon=20, fir=False,
             state_weight=1.0, input_weight=1e-6)


def _paper_problem(**changes) -> SynthesisProblem:
    return SynthesisProblem(**{**PAPER, **changes})


def outside_support(mat, support) -> int:
    """How many entries of `mat` are nonzero where `support` forbids them."""
    mat = sp.csr_array(mat)
    allowed = mat.multiply(sp.csr_array(support).astype(float))
    return int(np.count_nonzero(sp.csr_array(mat - allowed).data))


def assert_valid_maps(maps, feasibility_tol=1e-8):
    """The contract of every solution: R(k+1) = A R(k) + B M(k) holds (to feasibility_tol of the maps'
    scale) and no entry leaves its support."""
    worst, size = maps.feasibility_residual.max(), scale(maps.R, maps.M)
    assert worst <= feasibility_tol * size, (
        f"feasibility residual {worst:.3g} (scale {size:.3g}) per step: {maps.feasibility_residual}")
    assert len(maps.R) == len(maps.M) == maps.problem.T + 1
    for k in range(maps.problem.T + 1):
        assert outside_support(maps.R[k], maps.support_R(k)) == 0, f"R({k}) has entries outside its support"
        assert outside_support(maps.M[k], maps.support_M(k)) == 0, f"M({k}) has entries outside its support"
    return maps


@pytest.fixture(scope="session")
def paper_problem():
    """Factory: the paper's SynthesisProblem, with optional changes (paper_problem(fir=True))."""
    return _paper_problem


@pytest.fixture(scope="session")
def paper_maps(paper_maps):
    """The session's paper-ring maps (tests/conftest.py), checked against the contract here."""
    return assert_valid_maps(paper_maps)


@pytest.fixture
def check_maps():
    return assert_valid_maps
