"""Numerical health: truncation residual and internal stability of the implemented closed loop."""

import numpy as np
import pytest

from mesocircuit.analysis.health import numerical_health
from mesocircuit.compiler import compile_maps
from mesocircuit.graph import lower, simulate
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize


def _health(**problem):
    maps = synthesize(ring(), SynthesisProblem(**problem))
    compiled = compile_maps(maps)
    return maps, compiled.graph, numerical_health(compiled.graph, maps)


def test_paper_ring_implementation_is_internally_stable():
    maps, graph, health = _health(method="sls", locality=2, comm_speed=1, horizon=20)
    assert health.truncated and health.stable
    assert health.residual_norm == pytest.approx(maps.residual_norm) and health.residual_norm > 0
    assert health.spectral_radius < 1 and health.warning is None
    # the spectral radius is that of the step the executor runs
    assert health.state_dimension == lower(graph).n_z


def test_too_short_a_horizon_gives_an_unstable_implementation_and_a_warning():
    _, graph, health = _health(method="sls", locality=2, comm_speed=1, horizon=2)
    assert health.stable is False and health.spectral_radius > 1
    assert "NOT internally stable" in health.warning and "lengthen the horizon" in health.warning
    # and it really diverges when run
    w = np.random.default_rng(0).normal(size=(200, 8)) * 1e-3
    assert np.abs(simulate(graph, w).x_final).max() > 1e3


def test_mdesign_realization_feeds_forward_and_is_flagged():
    _, _, health = _health(method="mdesign", locality=2, comm_speed=1, horizon=20)
    assert health.stable is False
    assert health.spectral_radius == pytest.approx(1.8)  # the open-loop plant's own radius
    assert "M-Design" in health.warning


def test_fir_design_has_zero_residual():
    maps = synthesize(ring(actuated="all"), SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=10,
                                                           fir=True, input_weight=1.0))
    health = numerical_health(compile_maps(maps).graph, maps)
    assert not health.truncated and health.residual_norm == 0.0 and health.stable


def test_without_maps_the_residual_is_unavailable_not_zero(paper_compiled):
    health = numerical_health(paper_compiled.graph)
    assert health.residual_norm is None
    # everything the graph alone determines is still reported, and equals the run with maps
    with_maps = numerical_health(paper_compiled.graph, paper_compiled.maps)
    assert health.spectral_radius == with_maps.spectral_radius and health.truncated and health.stable


def test_a_graph_without_provenance_reports_method_and_truncation_as_unknown(paper_graph):
    import dataclasses

    from mesocircuit.graph import Provenance

    bare = dataclasses.replace(paper_graph, provenance=Provenance())
    health = numerical_health(bare)
    assert health.method is None and health.truncated is None and health.residual_norm is None
    # what the graph itself determines is still there
    assert health.spectral_radius == numerical_health(paper_graph).spectral_radius
