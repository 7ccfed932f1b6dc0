"""The compile tolerance's "dropped N of M gains" counts candidates from the constraint support (structure),
not from the nonzero floats a solver happens to leave: the same M for every solver and every machine."""

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis import RunSettings, synthesize


def _support_size(maps) -> int:
    """Entries the supports allow for the patch realization's gains: R(k), k = 2..T, and M(k), k = 1..T."""
    T = maps.horizon
    return (sum(int(maps.support_R(k).nnz) for k in range(2, T + 1))
            + sum(int(maps.support_M(k).nnz) for k in range(1, T + 1)))


def _dusted(maps, scale: float, seed: int):
    """The maps with every stored entry moved by noise of `scale` times the largest entry, and every support
    entry the solver left at exactly 0 filled with such noise (what another machine's round-off looks like)."""
    rng = np.random.default_rng(seed)
    top = max(float(np.abs(m.data).max(initial=0.0)) for m in maps.R + maps.M)

    def dust(mat, support):
        pattern = sp.csr_array(sp.csr_array(support, dtype=float) + abs(mat))
        pattern.data[:] = 1.0
        noise = sp.csr_array(pattern.multiply(rng.standard_normal(pattern.shape)) * (scale * top))
        return sp.csr_array(mat + noise)

    R = tuple(maps.R[:2]) + tuple(dust(maps.R[k], maps.support_R(k)) for k in range(2, maps.horizon + 1))
    M = (maps.M[0],) + tuple(dust(maps.M[k], maps.support_M(k)) for k in range(1, maps.horizon + 1))
    return dataclasses.replace(maps, R=R, M=M)


def test_candidates_are_the_support_entries(paper_compiled, paper_maps):
    total = paper_compiled.gains_kept + paper_compiled.gains_dropped
    assert total == _support_size(paper_maps)
    # the solver leaves some support entries at exactly 0 on the ring: they count as dropped
    stored = sum(int(np.count_nonzero(m.data)) for m in paper_maps.R[2:] + paper_maps.M[1:])
    assert stored < total


def test_round_off_dust_does_not_change_the_candidate_count(paper_compiled, paper_maps):
    dusty = compile_maps(_dusted(paper_maps, 1e-17, seed=3), tol=paper_compiled.tol)
    assert dusty.gains_kept + dusty.gains_dropped == paper_compiled.gains_kept + paper_compiled.gains_dropped
    # dust far below the tolerance is dropped, so the kept gains are the same too
    assert dusty.gains_kept == paper_compiled.gains_kept


def test_default_and_cvxpy_solvers_report_the_same_candidates(paper_spec, paper_compiled):
    pytest.importorskip("cvxpy")
    maps = synthesize(paper_spec.plant, paper_spec.problem, RunSettings(solver="cvxpy"))
    other = compile_maps(maps, tol=paper_compiled.tol)
    assert other.gains_kept + other.gains_dropped == paper_compiled.gains_kept + paper_compiled.gains_dropped


def test_lqr_candidates_are_every_entry_of_K(lqr_compiled):
    K = lqr_compiled.maps.K
    assert lqr_compiled.gains_kept + lqr_compiled.gains_dropped == K.size


def test_mdesign_candidates_are_the_support_of_M(mdesign_compiled):
    maps = mdesign_compiled.maps
    allowed = sum(int(maps.support_M(k).nnz) for k in range(0, maps.horizon + 1))
    assert mdesign_compiled.gains_kept + mdesign_compiled.gains_dropped == allowed
