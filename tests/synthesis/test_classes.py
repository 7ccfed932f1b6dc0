"""Column classes: columns share a solve exactly when their local problems are identical, however
the signatures are grouped (hashes may collide; every member is checked against its class)."""

from __future__ import annotations

import numpy as np
import pytest

import mesocircuit.synthesis.classes as classes_module
from mesocircuit.synthesis import SynthesisProblem, grid, ring, synthesize
from mesocircuit.synthesis.classes import column_classes
from mesocircuit.synthesis.hops import hop_table
from mesocircuit.synthesis.problem import RunSettings
from mesocircuit.synthesis.weights import weight_matrices

PROBLEM = SynthesisProblem(locality=2, comm_speed=1, horizon=12)


def _exact_classes(plant, radius):
    """Reference grouping: np.unique over the whole signature table (rows compared as numbers)."""
    Q, Ru = weight_matrices(plant, PROBLEM)
    table = hop_table(plant.topology, radius + 1)
    ball, hop = classes_module.canonical_balls(table)
    sig = classes_module._Signature(plant, Q, Ru, ball, hop, np.diff(table.indptr),
                                    classes_module.simple_structure(plant))
    rows = sig.rows(np.arange(plant.n_states))
    _, first, inverse = np.unique(rows, axis=0, return_index=True, return_inverse=True)
    return first[inverse.ravel()]      # each column's smallest identical column


@pytest.mark.parametrize("plant", [ring(60), grid(9, 7, actuated="all"), grid(8, 8, periodic=True, actuated="all")],
                         ids=lambda p: p.name)
def test_classes_are_exactly_the_identical_local_problems(plant):
    Q, Ru = weight_matrices(plant, PROBLEM)
    got = column_classes(plant, Q, Ru, 2.0)
    assert got.n_classes < plant.n_states          # these plants do share solves
    assert np.array_equal(got.representative[got.class_of], _exact_classes(plant, 2.0))


def test_a_hash_that_collides_everywhere_still_gives_exact_classes(monkeypatch):
    # all salts zero: every signature hashes to (0, 0), one group; the member-by-member check must
    # split it back into the true classes
    plant = grid(9, 7, actuated="all")
    Q, Ru = weight_matrices(plant, PROBLEM)
    real = np.random.default_rng

    class ZeroSalt:
        def __init__(self, seed):
            self.rng = real(seed)

        def integers(self, low, high, size, dtype):
            return np.zeros(size, dtype=dtype)

    monkeypatch.setattr(classes_module.np.random, "default_rng", ZeroSalt)
    got = column_classes(plant, Q, Ru, 2.0)
    exact = _exact_classes(plant, 2.0)
    # a collided member becomes its own class: never merged wrongly, possibly split finer
    rep = got.representative[got.class_of]
    assert np.array_equal(exact[rep], exact)


def test_a_jittered_plant_stops_after_its_first_block(monkeypatch):
    monkeypatch.setattr(classes_module, "_BLOCK_ENTRIES", 2**18)   # blocks of 1551 columns: several per plant
    plant = ring(4000, jitter=0.1, seed=3)
    Q, Ru = weight_matrices(plant, PROBLEM)
    got = column_classes(plant, Q, Ru, 2.0)
    assert got.n_classes == plant.n_states and got.ball is None


def test_shared_solves_give_the_maps_of_solving_every_column():
    plant = grid(9, 7, actuated="all")
    shared = synthesize(plant, PROBLEM, RunSettings(quiet=True))
    every = synthesize(plant, PROBLEM, RunSettings(quiet=True, share_identical=False))
    for a, b in zip(shared.R + shared.M, every.R + every.M):
        assert (abs(a - b).max() if (a - b).nnz else 0.0) <= 1e-10
