"""The implemented loop's health from the partitioned compile (a real LocalCluster of 2 workers): exact
through Fourier modes on the homogeneous ring, equal to the whole graph's radius; on a jittered ring a
rigorous upper bound from the distributed power iteration that contains the whole graph's radius."""

import pytest

from mesocircuit.core.methods import Method
from mesocircuit.partition.run import partitioned_compile
from mesocircuit.realizations import realization_for
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis import synthesize
from mesocircuit.synthesis.families import ring
from mesocircuit.synthesis.problem import SynthesisProblem

PROBLEM = SynthesisProblem(locality=2, comm_speed=1.0, horizon=20)


def _whole_radius(plant, problem=PROBLEM, realization=None):
    graph = compile_maps(synthesize(plant, problem), realization=realization).graph
    health = realization_for(Method.SLS, realization).health(graph)
    assert health.exact
    return health.spectral_radius


@pytest.mark.parametrize("P", [2, 7])
def test_the_ring_is_exact_through_fourier_modes_and_equals_the_whole_graph(cluster_client, P):
    plant = ring(40)
    res = partitioned_compile(plant, PROBLEM, P, client=cluster_client)
    h = res.health_report
    assert h.exact and "Fourier modes" in h.note and "the dominant eigenpair solves the compiled D_k" in h.note
    assert h.value == pytest.approx(_whole_radius(plant), rel=1e-9)
    assert h.stable and "spectral radius 0.6" in res.health


@pytest.mark.parametrize("P,realization", [(7, None), (3, "wires")])
def test_the_jittered_ring_is_bracketed_by_a_rigorous_upper_bound(cluster_client, P, realization):
    plant = ring(40, jitter=0.3, seed=3)
    res = partitioned_compile(plant, PROBLEM, P, client=cluster_client, realization=realization)
    h = res.health_report
    whole = _whole_radius(plant, realization=realization)
    assert not h.exact and "rigorous upper bound" in h.note and "not invariant" in h.note
    assert h.lower <= whole <= h.upper
    assert h.upper <= 1.01 * whole      # the bound is close, not just true


def test_mdesign_health_says_it_is_not_computed(cluster_client):
    res = partitioned_compile(ring(30), SynthesisProblem(locality=2, comm_speed=1.0, horizon=10, method="mdesign"),
                              2, client=cluster_client)
    assert res.health_report.value is None and "on one machine" in res.health
