"""Shared fixtures for the synthesis tests: the paper's problem, solved once, and the checks every
returned solution must pass (feasible to 1e-8, nothing outside its support)."""

import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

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
    """The contract of every solution: R(k+1) = A R(k) + B M(k) holds and no entry leaves its support."""
    assert maps.feasibility_residual.max() <= feasibility_tol, (
        f"feasibility residual {maps.feasibility_residual.max():.3g} per step: {maps.feasibility_residual}")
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
def paper_maps():
    return assert_valid_maps(synthesize(ring(), _paper_problem()))


@pytest.fixture
def check_maps():
    return assert_valid_maps
