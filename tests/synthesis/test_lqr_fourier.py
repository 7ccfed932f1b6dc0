"""The LQR reference through the discrete Fourier decomposition: equal to the dense DARE where both
run, used only when the shift symmetry is really there, and it makes the normalized cost available
on rings of any size (translation invariance: the same value as on small rings)."""

import numpy as np
import pytest

from mesocircuit.synthesis import SynthesisProblem, grid, ring, synthesize
from mesocircuit.synthesis.lqr import lqr_gain
from mesocircuit.linalg.symmetry import cyclic_shift
from mesocircuit.synthesis.lqr_fourier import fourier_lqr_cost, lqr_reference
from mesocircuit.synthesis.weights import weight_matrices


def _weights(plant, **kw):
    return weight_matrices(plant, SynthesisProblem(**kw))


def _dense_cost(plant, Q, Ru):
    return float(np.trace(lqr_gain(plant.dense_A(), plant.dense_B(), Q.toarray(), Ru.toarray())[1]))


@pytest.mark.parametrize("plant, shift", [
    (ring(8), 2),                                                  # the paper's ring: actuators every 2nd node
    (ring(16, actuated="all"), 1),
    (ring(12, spectral_radius=1.2, actuated=[0, 3, 6, 9]), 3),
    (ring(30, spectral_radius=0.9, actuated=[0, 10, 20]), 10),
], ids=["paper", "all", "every3", "every10"])
def test_fourier_reference_equals_the_dense_riccati_solution(plant, shift):
    Q, Ru = _weights(plant)
    assert cyclic_shift(plant, Q, Ru) == shift
    cost, cells, size = fourier_lqr_cost(plant, Q, Ru, shift)
    assert cells == plant.n_nodes // shift and size == shift
    assert cost == pytest.approx(_dense_cost(plant, Q, Ru), rel=1e-10)


def test_fourier_reference_with_a_matrix_input_weight_equals_the_dense_one():
    plant = ring(12, actuated="even")
    m = plant.n_inputs
    Ru = 0.1 * np.eye(m) + 0.02 * (np.roll(np.eye(m), 1, axis=1) + np.roll(np.eye(m), -1, axis=1))
    Q, Ru = _weights(plant, input_weight=Ru)
    shift = cyclic_shift(plant, Q, Ru)
    assert shift == 2
    assert fourier_lqr_cost(plant, Q, Ru, shift)[0] == pytest.approx(_dense_cost(plant, Q, Ru), rel=1e-10)


@pytest.mark.parametrize("plant, weights", [
    (ring(12, jitter=0.01), {}),                                  # jittered: no two nodes alike
    (ring(12, actuated=[0, 2, 4, 6, 8]), {}),                     # one actuator missing
    (ring(12), dict(state_weight=np.linspace(1.0, 2.0, 12))),     # Q differs between nodes
    (grid(4, 4), {}),                                              # a grid is not periodic
], ids=["jittered", "actuators", "weights", "grid"])
def test_no_symmetry_is_claimed_where_there_is_none(plant, weights):
    Q, Ru = _weights(plant, **weights)
    assert cyclic_shift(plant, Q, Ru) is None
    ref = lqr_reference(plant, Q, Ru, None)
    assert ref.method == "dense" and ref.cost == pytest.approx(_dense_cost(plant, Q, Ru), rel=1e-12)


def test_normalized_cost_of_large_homogeneous_rings_equals_the_small_ring_value():
    problem = SynthesisProblem(locality=2, comm_speed=1, horizon=20)
    small = synthesize(ring(8), problem)
    for n in (1500, 3000):  # above the dense limit: only the Fourier reference can normalize these
        big = synthesize(ring(n), problem)
        assert big.lqr_method == "fourier"
        assert big.normalized_cost == pytest.approx(small.normalized_cost, abs=1e-3)
    dense = synthesize(ring(64), problem.replace())
    Q, Ru = _weights(ring(64))
    assert dense.lqr_cost == pytest.approx(_dense_cost(ring(64), Q, Ru), rel=1e-10)


def test_a_large_plant_without_symmetry_says_why_the_reference_is_missing():
    maps = synthesize(ring(1200, jitter=0.1), SynthesisProblem(locality=2, comm_speed=1, horizon=10))
    assert maps.lqr_cost is None and maps.normalized_cost is None and maps.lqr_method is None
    assert "not invariant under a cyclic node shift" in maps.lqr_note and "1100" in maps.lqr_note
    assert maps.lqr_note in maps.notes
