"""Jittered (heterogeneous) generated plants: reproducible from the seed, every weight moved on its own
within the stated relative bound, and no two columns with the same local problem."""

import numpy as np
import pytest

from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import SynthesisProblem, chain, grid, ring
from mesocircuit.synthesis.classes import column_classes
from mesocircuit.synthesis.weights import weight_matrices


@pytest.mark.parametrize("build", [lambda **kw: ring(30, **kw), lambda **kw: chain(20, **kw),
                                   lambda **kw: grid(5, 6, **kw)], ids=["ring", "chain", "grid"])
def test_the_same_seed_gives_the_same_plant_and_another_seed_another(build):
    first, again, other = build(jitter=0.1, seed=3), build(jitter=0.1, seed=3), build(jitter=0.1, seed=4)
    assert np.array_equal(first.A.toarray(), again.A.toarray())
    assert not np.array_equal(first.A.toarray(), other.A.toarray())
    assert first.name == again.name and first.name.endswith("-jitter0.1-seed3")


@pytest.mark.parametrize("build", [lambda **kw: ring(30, **kw), lambda **kw: grid(5, 6, **kw)], ids=["ring", "grid"])
def test_every_entry_moves_on_its_own_within_the_relative_bound(build):
    base, jittered = build(), build(jitter=0.2, seed=0)
    A0, A1 = base.A.toarray(), jittered.A.toarray()
    assert np.array_equal(A0 != 0, A1 != 0)          # same couplings: jitter never adds or removes one
    ratio = A1[A0 != 0] / A0[A0 != 0]
    assert np.all(np.abs(ratio - 1) <= 0.2) and np.all(ratio != 1)
    assert np.unique(ratio).size == ratio.size        # each coupling (each direction) and self-weight alone
    # Perron-Frobenius: the spectral radius stays within the same relative bound
    rho = np.abs(np.linalg.eigvals(A1)).max()
    assert 0.8 * 1.8 <= rho <= 1.2 * 1.8
    assert np.array_equal(jittered.B.toarray(), base.B.toarray())


@pytest.mark.parametrize("build", [lambda **kw: ring(40, **kw), lambda **kw: chain(30, **kw),
                                   lambda **kw: grid(12, 12, **kw)], ids=["ring", "chain", "grid"])
def test_no_two_columns_of_a_jittered_plant_share_a_local_problem(build):
    homogeneous, jittered = build(), build(jitter=0.05, seed=2)
    Q, Ru = weight_matrices(jittered, SynthesisProblem(locality=2, comm_speed=1, horizon=10))
    # the same test finds repeated local problems on the homogeneous plant, and none on the jittered one
    assert column_classes(homogeneous, Q, Ru, 2.0).n_classes < homogeneous.n_states
    assert column_classes(jittered, Q, Ru, 2.0).n_classes == jittered.n_states


@pytest.mark.parametrize("bad, error", [(dict(jitter=1.0), InputError), (dict(jitter=-0.1), InputError),
                                        (dict(jitter=float("nan")), InputError), (dict(jitter="x"), TypeError),
                                        (dict(jitter=0.1, seed=-1), InputError), (dict(jitter=0.1, seed=1.5), InputError),
                                        (dict(jitter=0.1, seed="1"), TypeError)])
def test_bad_jitter_or_seed_is_refused_with_the_range(bad, error):
    # a wrong value is an InputError, a wrong type (text) a TypeError
    with pytest.raises(error, match="jitter must be a number in \\[0, 1\\)|seed must be an integer >= 0"):
        ring(10, **bad)
