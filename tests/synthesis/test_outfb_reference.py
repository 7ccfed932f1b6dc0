"""The centralized output-feedback reference through the discrete Fourier decomposition
(outfb_reference.fourier_centralized_h2): equal to the dense Riccati solves wherever the plant and its
sensors are translation invariant, refused (None) where they are not, and what the synthesis uses
by default at sizes the dense solves cannot reach."""

from __future__ import annotations

import pytest

from mesocircuit.synthesis import SynthesisProblem, ring
from mesocircuit.synthesis.outfb.reference import centralized_h2, fourier_centralized_h2
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback
from mesocircuit.synthesis.weights import weight_matrices

PROBLEM = SynthesisProblem(horizon=20, locality=2, comm_speed=1, act_delay=0, fir=False, input_weight=1e-6)


@pytest.mark.parametrize("n, sensed, sigma_v", [(8, "all", 0.1), (40, "all", 0.0), (40, "even", 0.1),
                                                 (24, "even", 1.0)])
def test_fourier_reference_equals_dense_riccati(n, sensed, sigma_v):
    plant = ring(n=n)
    meas = measurement(plant, sensed, sigma_v=sigma_v)
    Q, Ru = weight_matrices(plant, PROBLEM)
    cost, note = fourier_centralized_h2(plant, meas, Q, Ru)
    assert cost == pytest.approx(centralized_h2(plant, meas, Q, Ru), rel=1e-10)
    assert "2-node shift" in note


def test_no_fourier_reference_without_translation_invariance():
    Q, Ru = weight_matrices(ring(n=16), PROBLEM)
    jittered = ring(n=16, jitter=0.1, seed=1)
    assert fourier_centralized_h2(jittered, measurement(jittered, "all"), Q, Ru) is None
    plant = ring(n=16)   # the plant is invariant, its sensors (nodes 0 and 5) are not
    assert fourier_centralized_h2(plant, measurement(plant, [0, 5]), Q, Ru) is None


def test_synthesis_normalizes_by_the_fourier_reference_beyond_the_dense_limit(monkeypatch):
    from mesocircuit.synthesis.outfb import reference as outfb_reference

    monkeypatch.setattr(outfb_reference, "AUTO_DENSE_LIMIT", 10)
    plant = ring(n=48)
    meas = measurement(plant, "all", sigma_v=0.1)
    maps = synthesize_output_feedback(plant, PROBLEM, meas)
    assert "Fourier" in maps.reference_note
    Q, Ru = weight_matrices(plant, PROBLEM)
    assert maps.reference_cost == pytest.approx(centralized_h2(plant, meas, Q, Ru), rel=1e-10)
    assert maps.normalized_cost > 1
    jittered = ring(n=48, jitter=0.05, seed=2)   # no Fourier decomposition, above the dense limit: skipped
    skipped = synthesize_output_feedback(jittered, PROBLEM, measurement(jittered, "all", sigma_v=0.1))
    assert skipped.reference_cost is None and "dense-Riccati limit 10" in skipped.reference_note


@pytest.mark.parametrize("sense_delay", [1, 2])
def test_with_a_sensing_delay_the_reference_is_what_unconstrained_sls_approaches(sense_delay):
    """With a sensing delay s the SLS controller reads y(0..t-s); the reference reads the same (issue 29:
    it read y(t), so the long-horizon unconstrained design looked worse than optimal, normalized > 1)."""
    from mesocircuit.synthesis import chain

    plant = chain(n=4, spectral_radius=1.2, actuated="even")
    meas = measurement(plant, "odd", sigma_v=0.5, sigma_w=1.0)
    problem = SynthesisProblem(horizon=40, locality=None, comm_speed=None, sense_delay=sense_delay, input_weight=1.0)
    maps = synthesize_output_feedback(plant, problem, meas)
    assert maps.h2_cost == pytest.approx(maps.reference_cost, rel=1e-6)
    assert f"y(0..t-{sense_delay})" in maps.reference_note
    undelayed = synthesize_output_feedback(plant, problem.replace(sense_delay=0), meas)
    assert undelayed.reference_cost < maps.reference_cost * (1 - 1e-3)  # reading later costs more


@pytest.mark.parametrize("sensed, sigma_v", [("all", 0.1), ("even", 0.1), ("all", 0.0)])
def test_fourier_reference_with_a_sensing_delay_equals_dense_riccati(sensed, sigma_v):
    plant = ring(n=16)
    meas = measurement(plant, sensed, sigma_v=sigma_v)
    Q, Ru = weight_matrices(plant, PROBLEM)
    cost, note = fourier_centralized_h2(plant, meas, Q, Ru, sense_delay=3)
    assert cost == pytest.approx(centralized_h2(plant, meas, Q, Ru, sense_delay=3), rel=1e-10)
    assert cost > fourier_centralized_h2(plant, meas, Q, Ru)[0]
    assert "y(0..t-3)" in note
