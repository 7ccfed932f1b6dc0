"""Ablation of the paper ring's pathways: the computed facts, checked against direct execution of
the ablated graphs."""

import dataclasses
import json

import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InputError
from mesocircuit.experiments import ablate, ablate_blocks
from mesocircuit.experiments.loop import simulated_h2
from mesocircuit.graph.execute import lower, simulate
from mesocircuit.graph.ir import BlockKind
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize


def test_removing_all_predictive_or_all_communicative_ifps_breaks_the_loop(paper_ablation):
    by = {e.pathway: e for e in paper_ablation.classes if e.pathway != "forward"}
    assert set(by) == {"predictive_ifp", "communicative_ifp"}
    for e in by.values():
        # the claim: unstable or at least 10% costlier; on the paper ring both are unstable
        assert (not e.stable) or e.cost_ratio >= 1.10
        assert not e.stable and e.cost_ratio is None and e.spectral_radius > 1


def test_an_unstable_ablation_is_unstable_in_the_executed_graph(paper_ablation):
    """The companion's spectral radius is that of the ablated graph's own one-step map, and the
    executed impulse response grows at that rate."""
    e = next(e for e in paper_ablation.classes if e.pathway == "communicative_ifp")
    graph = paper_ablation.graph_of(e)
    phi = lower(graph).Phi.toarray()
    assert abs(np.abs(np.linalg.eigvals(phi)).max() - e.spectral_radius) < 1e-6
    w = np.zeros((600, graph.n_states))
    w[0, 3] = 1.0
    x = simulate(graph, w).x
    growth = (np.linalg.norm(x[599]) / np.linalg.norm(x[399])) ** (1 / 200)
    assert abs(growth - e.spectral_radius) < 1e-3


def test_removing_nothing_reproduces_the_intact_cost(paper_compiled, paper_maps, paper_ablation):
    nothing = ablate_blocks(paper_compiled, {"nothing": []}).classes[0]
    assert nothing.stable and nothing.gains.size == 0
    assert abs(nothing.h2 - paper_ablation.intact_h2) <= 1e-9 * paper_ablation.intact_h2
    # and the intact cost is the executed loop's: impulses on every state, vectorized executor
    assert abs(simulated_h2(paper_compiled.graph, 400, paper_maps) - paper_ablation.intact_h2) <= 1e-9 * paper_ablation.intact_h2


def test_cost_ratios_equal_direct_simulation_of_the_ablated_graphs(paper_graph, paper_maps, paper_ablation):
    intact = simulated_h2(paper_graph, 400, paper_maps)
    picks = [max(paper_ablation.nodes, key=lambda e: e.cost_ratio), min(paper_ablation.nodes, key=lambda e: e.cost_ratio),
             max(paper_ablation.links, key=lambda e: e.cost_ratio), min(paper_ablation.links, key=lambda e: e.cost_ratio)]
    for e in picks:
        assert e.stable and e.converged
        steps = 4 * e.horizon
        direct = simulated_h2(paper_ablation.graph_of(e), steps, paper_maps) / intact
        assert abs(direct - e.cost_ratio) <= 1e-9 * e.cost_ratio, e.removed


def test_a_link_with_negligible_gains_costs_nothing(paper_spec):
    spec = paper_spec.with_overrides(locality=3)
    compiled = compile_maps(synthesize(spec.plant, spec.problem, spec.settings), tol=spec.compile_tol)
    graph = compiled.graph
    result = ablate(compiled, groups=("links",))
    largest = np.abs(graph.value[graph.kind == BlockKind.GAIN]).max()
    tiny = [e for e in result.links if np.abs(graph.value[e.gains]).max() < 1e-6 * largest]
    assert tiny, "the d = 3 ring has links whose gains are all below 1e-6 of the largest"
    for e in tiny:
        assert e.stable and abs(e.cost_ratio - 1) < 1e-6


def test_a_link_ablation_equals_a_hand_built_graph_without_the_link(paper_maps, paper_ablation):
    e = max(paper_ablation.links, key=lambda e: e.cost_ratio)
    j, i = e.source, e.target
    plant = paper_maps.plant
    rows_r = np.flatnonzero(plant.state_node == i)
    rows_m = np.flatnonzero(plant.actuator_node == i)
    cols = np.flatnonzero(plant.state_node == j)

    def without(mat, rows):
        mat = sp.lil_array(mat.copy())
        for r in rows:
            for c in cols:
                mat[r, c] = 0.0
        return sp.csr_array(mat)

    R = tuple([paper_maps.R[0], paper_maps.R[1]] + [without(r, rows_r) for r in paper_maps.R[2:]])
    M = tuple(without(m, rows_m) for m in paper_maps.M)
    hand = compile_maps(dataclasses.replace(paper_maps, R=R, M=M), tol=paper_ablation.graph.provenance.tol).graph
    ablated = paper_ablation.graph_of(e)
    # the pass left no link j -> i: the reader i holds nothing of node j
    links = ablated.blocks_of(BlockKind.LINK)
    assert not any(ablated.source_node_of(b) == j and ablated.node[b] == i for b in links)
    w = np.zeros((120, plant.n_states))
    w[0, j] = 1.0
    w[3, i] = -0.5
    ref = simulate(hand, w, executor="reference")
    vec = simulate(ablated, w, executor="vectorized")
    np.testing.assert_allclose(vec.x, ref.x, atol=1e-12)
    np.testing.assert_allclose(vec.u, ref.u, atol=1e-12)
    assert abs(simulated_h2(hand, 4 * e.horizon, paper_maps) / paper_ablation.intact_h2 - e.cost_ratio) < 1e-9


def test_every_communicative_ifp_is_ablated_once(paper_ablation):
    from mesocircuit.analysis import count_pathways

    counts = count_pathways(paper_ablation.graph).realized
    assert len(paper_ablation.links) == counts["communicative_ifp"]
    assert len({(e.source, e.target) for e in paper_ablation.links}) == len(paper_ablation.links)
    assert len(paper_ablation.nodes) == counts["predictive_ifp"]
    assert sum(e.pathway == "forward" for e in paper_ablation.classes) == paper_ablation.graph.n_inputs


def test_the_json_follows_the_contract(paper_ablation):
    data = json.loads(json.dumps(paper_ablation.to_dict()))
    for group in ("classes", "nodes", "links"):
        assert isinstance(data[group], list) and data[group]
        for entry in data[group]:
            assert {"removed", "stable", "spectral_radius", "cost_ratio"} <= set(entry)
            assert isinstance(entry["stable"], bool)
            assert (entry["cost_ratio"] is None) == (not entry["stable"])
    for entry in data["links"]:
        assert 0 <= entry["source"] < 8 and 0 <= entry["target"] < 8 and entry["source"] != entry["target"]
    assert data["intact"]["horizon"] >= 64 and "horizon" in data["method"]["cost"]


def test_low_rank_poles_agree_with_the_companion(monkeypatch):
    """Beyond the dense companion's size the new poles come from the low-rank factor; on a 12-node
    ring both are computable and give the same verdicts."""
    import mesocircuit.experiments.ablation_measures as ablation_measures

    plant = ring(12, spectral_radius=1.8, actuated=list(range(0, 12, 2)))
    problem = SynthesisProblem(method="sls", horizon=15, locality=2, comm_speed=1, act_delay=0, fir=False)
    graph = compile_maps(synthesize(plant, problem))
    exact = ablate(graph, groups=("nodes", "links"))
    monkeypatch.setattr(ablation_measures, "COMPANION_LIMIT", 0)
    fast = ablate(graph, groups=("nodes", "links"))
    assert "companion" in exact.radius_method and "low-rank" in fast.radius_method
    a = np.array([e.spectral_radius for e in exact.entries])
    b = np.array([e.spectral_radius for e in fast.entries])
    assert np.array_equal(a < 1, b < 1)
    assert np.max(np.abs(a - b)) < 1e-2
    far = a > 1.25 * exact.intact_spectral_radius    # poles away from the intact cluster: exact
    assert far.any() and np.max(np.abs(a - b)[far]) < 1e-6
    ca = np.array([e.cost_ratio for e in exact.entries])
    cb = np.array([e.cost_ratio for e in fast.entries])
    np.testing.assert_allclose(ca, cb, rtol=1e-12)


def test_ablation_refuses_a_controller_without_ifps(paper_spec):
    with pytest.raises(InputError, match="SLS"):
        ablate(paper_spec.with_overrides(method="lqr"))
    with pytest.raises(InputError, match="group"):
        ablate(paper_spec, groups=("edges",))
