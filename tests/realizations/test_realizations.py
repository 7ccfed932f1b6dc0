"""Every realization of one SLS design, through every pass: executing its graph reproduces R, M up to T
(the realization check, equal to the compiler's price), it is causal, its edges classify as the
compiler meant, its implemented loop's health is what executing it shows, it draws, and its
state-space form closes the same loop. Plus the registry: names, refusals, what a graph records."""

import dataclasses

import numpy as np
import pytest

from mesocircuit.analysis import check_realization
from mesocircuit.analysis.causality import check_causality
from mesocircuit.analysis.classify import classify_edges
from mesocircuit.analysis.health import numerical_health
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InputError
from _growth import executed_growth
from mesocircuit.graph.export_dot import to_dot
from mesocircuit.core.methods import Method, Realization
from mesocircuit.realizations import realization_for, registered
from mesocircuit.synthesis import SynthesisProblem, chain, ring, synthesize

REALIZATIONS = ("patch", "wires", "broadcast", "plant-model")


@pytest.fixture(scope="module")
def stable_ring_maps():
    # the paper's ring made open-loop stable (spectral radius 0.9): the plant model's loop is then stable
    return synthesize(ring(8, 0.9, "even"), SynthesisProblem(locality=2, comm_speed=1, horizon=20))


@pytest.fixture(scope="module")
def chain_design():
    return synthesize(chain(4, 1.2, [0, 2]), SynthesisProblem(locality=2, comm_speed=1, horizon=10))


@pytest.mark.parametrize("realization", REALIZATIONS)
@pytest.mark.parametrize("design", ["paper_maps", "stable_ring_maps", "chain_design"])
def test_executing_every_realization_reproduces_the_maps_up_to_t(design, realization, request):
    maps = request.getfixturevalue(design)
    compiled = compile_maps(maps, realization=realization)
    graph = compiled.graph
    check = check_realization(graph, maps, grouping="none")
    scale = max(abs(r).max() for r in maps.R)
    # the tolerance (1e-10 of the largest gain) is the only deviation, and the price names it exactly
    assert check.max_error <= 1e-9 * scale
    assert check.max_error == pytest.approx(compiled.realization_error, rel=1e-6, abs=1e-15)
    assert check_causality(graph).ok
    classify_edges(graph, check=True)
    assert graph.provenance.realization == (None if realization == "patch" else realization)


@pytest.mark.parametrize("realization", ["patch", "wires", "broadcast"])
def test_the_three_delta_hat_realizations_implement_the_same_loop(paper_maps, realization):
    health = numerical_health(compile_maps(paper_maps, realization=realization).graph)
    patch = numerical_health(compile_maps(paper_maps).graph)
    assert health.spectral_radius == patch.spectral_radius and health.spectral_radius == pytest.approx(0.6, abs=1e-9)


def test_the_plant_model_keeps_the_plants_modes(paper_maps, stable_ring_maps):
    # DESIGN.md section 8: delta-hat = w(t-1), so the loop keeps A's modes: rho = 1.8 on the paper's
    # ring (unstable), 0.9 on the stable ring; executing the graph shows the same growth
    for maps, rho in ((paper_maps, 1.8), (stable_ring_maps, 0.9)):
        graph = compile_maps(maps, realization="plant-model").graph
        health = numerical_health(graph)
        assert health.spectral_radius == pytest.approx(rho, rel=1e-12) and health.exact
        assert health.stable is (rho < 1)
        assert executed_growth(graph, 800) == pytest.approx(rho, rel=1e-3)


def test_a_plant_model_whose_model_differs_from_the_plant_reports_the_executed_loop(stable_ring_maps):
    graph = compile_maps(stable_ring_maps, realization="plant-model").graph
    from mesocircuit.graph.ir import Role

    value = graph.value.copy()
    a_gains = np.flatnonzero(graph.role == Role.A_GAIN)
    value[a_gains] *= 1.3                        # a model 30% off
    wrong = graph.rebuilt(value=value)
    health = numerical_health(wrong)
    assert "one-step map" in health.note
    assert health.spectral_radius == pytest.approx(executed_growth(wrong, 1500), rel=1e-3)


def test_the_plant_model_is_refused_where_it_cannot_be_causal(paper_maps):
    # a = 1, c = 1/2: a neighbour's x(t-1) arrives lambda(1) = 1 + 2 - 1 = 2 steps late (hand-made:
    # no feasible design of a coupled plant has this, DESIGN.md section 8)
    slow = dataclasses.replace(paper_maps, problem=paper_maps.problem.replace(act_delay=1, comm_speed=0.5))
    with pytest.raises(InputError, match="plant-model realization is not causal.*a \\+ ceil\\(1/c\\) <= 2"):
        compile_maps(slow, realization="plant-model")


@pytest.mark.parametrize("realization", REALIZATIONS)
def test_every_realization_draws(paper_maps, realization):
    graph = compile_maps(paper_maps, realization=realization).graph
    network, node = to_dot(graph).source, to_dot(graph, node=2).source
    assert "latency" in network and "cluster_node_2" in node
    if realization == "plant-model":
        # the model's gains, named after their plant entry: node 2 predicts x2 from x1, x2, x3 and u1
        assert all(f"A[2,{j}]" in node for j in (1, 2, 3)) and "B[2,1]" in node


@pytest.mark.parametrize("realization", REALIZATIONS)
def test_the_state_space_controller_closes_the_designed_loop(chain_design, realization):
    pytest.importorskip("control")
    from mesocircuit.interop import to_statespace

    maps = chain_design
    ss = to_statespace(compile_maps(maps, realization=realization))
    A, B = maps.plant.dense_A(), maps.plant.dense_B()
    Ac, Bc, Cc, Dc = (np.asarray(getattr(ss, name)) for name in "ABCD")
    n, T = maps.n_states, maps.horizon
    for j in range(n):
        x, xi = np.zeros(n), np.zeros(Ac.shape[0])
        for k in range(T + 1):
            u = Cc @ xi + Dc @ x
            assert np.abs(x - maps.R[k].toarray()[:, j]).max() <= 1e-9
            assert np.abs(u - maps.M[k].toarray()[:, j]).max() <= 1e-9
            xi = Ac @ xi + Bc @ x
            x = A @ x + B @ u + (np.eye(n)[j] if k == 0 else 0.0)


def test_a_fresh_process_asking_the_registry_module_first_finds_every_realization():
    """The registry is filled by the realization modules as the package imports them, not by base.py importing
    the package: a program whose first import is realizations/base.py still finds every circuit. A consumer's
    hooks come with the consumer (its package registers them), never from the realization layer importing it:
    none before any module of mesocircuit.analysis is imported, output feedback's as soon as one is."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from mesocircuit.realizations.base import hook_for, registered, realization_for\n"
            "print(*sorted(r.value for r in registered()), realization_for('sls').name.value,\n"
            "      hook_for('output-feedback', 'analysis.analyze'), 'mesocircuit.analysis' in sys.modules)\n"
            "import mesocircuit.analysis.memory\n"
            "print(hook_for('output-feedback', 'analysis.analyze').__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == [*sorted(r.value for r in Realization), "patch", "None", "False", "analyze_outfb"]


def test_the_registry_names_every_realization_and_refuses_what_does_not_fit(paper_maps, lqr_compiled):
    assert set(registered()) == set(Realization)
    assert realization_for("sls").name == Realization.PATCH and realization_for(Method.LQR).name == "lqr"
    with pytest.raises(InputError, match="realization 'ribbons' is unknown; choose one of lqr, mdesign, patch"):
        compile_maps(paper_maps, realization="ribbons")
    with pytest.raises(InputError, match="'wires' does not realize a lqr design; choose one of lqr"):
        compile_maps(lqr_compiled.maps, realization="wires")
    # the enums are their JSON strings
    assert Method.SLS == "sls" and f"{Realization.PLANT_MODEL}" == "plant-model"


def test_the_ablation_tools_refuse_the_plant_model_by_its_interface(paper_maps):
    from mesocircuit.experiments.loop import implemented_loop

    with pytest.raises(InputError, match="plant-model"):
        implemented_loop(compile_maps(paper_maps, realization="plant-model").graph)
