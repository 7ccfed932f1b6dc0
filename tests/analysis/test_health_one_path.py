"""One health path (DESIGN.md section 7, issue 29): nilpotency is decided structurally before any eigenvalue,
compile and ablate report the same radius for the same graph, and a radius is printed with only the digits
that survive a round-off-sized change of the entries."""

import numpy as np
import pytest

from mesocircuit.analysis.health import numerical_health, radius_text
from mesocircuit.linalg.spectral import spectral_radius_of
from mesocircuit.spec import spec_from_options


def test_a_fir_design_is_exactly_nilpotent_in_compile_and_in_ablate():
    """ablate's intact row read 0.0929 (dense companion eigenvalues of round-off) where compile says 0."""
    from mesocircuit.spec.controller import compile_spec
    from mesocircuit.experiments import ablate

    spec = spec_from_options(kind="chain", nodes=8, fir=True, locality="none")
    built = compile_spec(spec)
    health = numerical_health(built.graph, built.maps)
    assert health.exact and health.spectral_radius == 0.0
    result = ablate(built.compiled, groups=("classes",))
    assert result.intact_spectral_radius == health.spectral_radius
    assert result.to_dict()["intact"]["spectral_radius"] == 0.0
    assert result.intact_radius_text == radius_text(health.spectral_radius, *health.bounds, health.exact)
    # compare and sweep read the same health path
    from mesocircuit.experiments.compare import compare
    from mesocircuit.experiments.sweeps import sweep

    assert compare(spec, realizations=("patch",)).rows[0]["spectral_radius"] == 0.0
    row = sweep(spec, {"horizon": ["20"]}, workers=1, progress=False).rows[0]
    assert row["spectral_radius"] == 0.0 and row["stable"] is True


def test_an_output_feedback_fir_loop_is_nilpotent_by_structure():
    """Its companion has every pole at 0 only through cancellations: dense eigenvalues gave 0.0761, and a
    1e-15 change of the gains moved them between 0.072 and 0.079. Both feasibility recursions and the FIR
    ends hold for the kept gains, so the loop is finite, exactly, whatever the round-off."""
    from mesocircuit.pipeline import run

    spec = spec_from_options(kind="chain", nodes=6, fir=True, horizon=8, locality="none", feedback="output",
                             sensed="all", measurement_noise=0.1)
    result = run(spec)
    health = numerical_health(result.compiled.graph)
    assert health.exact and health.spectral_radius == 0.0 and health.stable is True
    assert "every pole is at 0" in health.note
    assert "spectral radius 0.0000 (internally stable)" in result.text


def test_a_radius_at_the_mercy_of_round_off_is_printed_as_a_bound():
    """A nilpotent matrix written in a dense basis: its computed eigenvalues are round-off of size
    1e-16^(1/6), and a change of 1e-15 in its entries moves them; the report is a bracket that holds them."""
    rng = np.random.default_rng(3)
    k = 6
    V = rng.standard_normal((k, k)) + 3 * np.eye(k)
    nilpotent = V @ np.diag(np.ones(k - 1), 1) @ np.linalg.inv(V)
    rho = spectral_radius_of(nilpotent)
    assert not rho.exact and rho.lower <= rho.value <= rho.upper
    for seed in range(4):
        nudge = 1.0 + 1e-15 * np.random.default_rng(seed).standard_normal((k, k))
        assert rho.lower <= spectral_radius_of(nilpotent * nudge).value <= rho.upper
    text = radius_text(rho.value, rho.lower, rho.upper, rho.exact)
    assert text.startswith("<= ") or text.startswith("in [")
    # a well-conditioned radius keeps its four decimals
    ring = spectral_radius_of(np.diag([0.6, -0.3, 0.1]) + np.diag([0.2, 0.2], 1))
    assert ring.exact and radius_text(ring.value, ring.lower, ring.upper, ring.exact) == "0.6000"
