"""Rank-deficient column problems (FIR conditions, multi-state nodes, sensing delays make constraints
redundant): the default column-wise solver finds the exact optimum and the same feasibility verdict
as an independent solve; ill-scaled input is a numerical failure, never "infeasible"; the diagnosis
of a huge delay stays bounded; cvxpy's status and warnings reach the maps' notes."""

import warnings

import networkx as nx
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _budget import budget

from mesocircuit.core.errors import InfeasibleError, SolverError
from mesocircuit.synthesis import Plant, RunSettings, SynthesisProblem, ring, synthesize
from mesocircuit.synthesis.columns import ColumnContext, assemble_column
from mesocircuit.synthesis.hops import hop_table, hops_within
from mesocircuit.synthesis.weights import weight_matrices
from mesocircuit.synthesis.swing import swing_plant


def oscillator_graph(seed: int) -> Plant:
    """9 nodes, 2 states per node: a rotating, growing or decaying oscillator block per node, coupled
    through the velocity states on a ring, path or 3 x 3 grid (drawn), actuators on a drawn state."""
    rng = np.random.default_rng(seed)
    kind = rng.integers(3)
    graph = [nx.cycle_graph(9), nx.path_graph(9), nx.convert_node_labels_to_integers(nx.grid_2d_graph(3, 3))][kind]
    theta, rho = rng.uniform(0.1, 1.5, 9), rng.uniform(0.9, 1.6, 9)
    blocks = [r * np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]) for r, t in zip(rho, theta)]
    A = sp.block_diag(blocks).tolil()
    for u, v in graph.edges:
        w = rng.uniform(0.05, 0.5)
        A[2 * u + 1, 2 * v] += w
        A[2 * v + 1, 2 * u] += w
    count = int(rng.integers(5, 10))
    actuated = np.sort(rng.choice(9, count, replace=False))
    gain = 10 ** rng.uniform(-2, 0)
    rows = 2 * actuated + rng.integers(0, 2, count)
    B = sp.csr_array((np.full(count, gain), (rows, np.arange(count))), shape=(18, count))
    return Plant(A=sp.csr_array(A), B=B, state_node=np.repeat(np.arange(9), 2), actuator_node=actuated,
                 topology=graph)


def _quiet_cvxpy(plant, problem):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # cvxpy's warnings must become notes, not escape
        return synthesize(plant, problem, RunSettings(solver="cvxpy", lqr_reference=False))


@pytest.mark.parametrize("seed, horizon, sense_delay", [(29, 10, 0), (29, 11, 1), (3, 10, 0)])
def test_a_feasible_fir_oscillator_graph_is_solved_not_called_infeasible(seed, horizon, sense_delay, check_maps):
    # main before this fix: "infeasible (constraint residual 2e-8 .. 1e-7)" from the least-squares fallback
    plant = oscillator_graph(seed)
    problem = SynthesisProblem(locality=3, comm_speed=1, horizon=horizon, fir=True, sense_delay=sense_delay,
                               input_weight=1.0)
    maps = check_maps(synthesize(plant, problem, RunSettings(lqr_reference=False)))
    reference = _quiet_cvxpy(plant, problem)
    assert maps.h2_cost == pytest.approx(reference.h2_cost, rel=1e-8)
    assert maps.feasibility_residual.max() <= 1e-10 * max(1.0, max(abs(r.data).max(initial=0) for r in maps.R))


def _dense_reference_cost(plant, problem) -> float:
    """The whole problem's optimum by an independent dense method: SVD null space of every column's
    constraints and a least-squares solve of the reduced system."""
    Q, Ru = weight_matrices(plant, problem)
    radius = problem.radius(np.arange(problem.T + 1))
    ctx = ColumnContext.build(plant, problem, hops_within(hop_table(plant.topology, radius.max() + 1), radius.max()),
                              Q, Ru)
    total = 0.0
    for j in range(plant.n_states):
        col = assemble_column(ctx, j)
        z0 = np.linalg.lstsq(col.C, col.b, rcond=None)[0]
        Z = sla.null_space(col.C)
        w = np.linalg.lstsq(Z.T @ col.H @ Z, -(Z.T @ col.H @ z0), rcond=None)[0]
        z = z0 + Z @ w
        total += 0.5 * z @ col.H @ z
    return total


@pytest.mark.parametrize("plant, problem", [
    pytest.param(swing_plant(nx.path_graph(6), 1.0, 0.2), SynthesisProblem(locality=3, comm_speed=1, horizon=12,
                                                                           input_weight=1.0), id="swing-chain"),
    pytest.param(swing_plant(nx.path_graph(6), 1.0, 0.2), SynthesisProblem(locality=2, comm_speed=1, horizon=12,
                                                                           fir=True, input_weight=1.0),
                 id="swing-chain-fir"),
    pytest.param(oscillator_graph(29), SynthesisProblem(locality=3, comm_speed=1, horizon=10, fir=True,
                                                        input_weight=1.0), id="oscillators-fir"),
    pytest.param(oscillator_graph(3), SynthesisProblem(locality=3, comm_speed=1, horizon=10, sense_delay=1,
                                                       input_weight=1.0), id="oscillators-sense-delay"),
])
def test_the_columnwise_optimum_is_exact(plant, problem):
    maps = synthesize(plant, problem, RunSettings(lqr_reference=False))
    assert maps.h2_cost == pytest.approx(_dense_reference_cost(plant, problem), rel=1e-9)


# ---------------------------------------------------------------- random rank-deficient plants

@st.composite
def _small_problems(draw):
    nodes = draw(st.integers(2, 4))
    graph = nx.path_graph(nodes) if draw(st.booleans()) else nx.cycle_graph(max(nodes, 3))
    nodes = graph.number_of_nodes()
    per = draw(st.integers(1, 2))
    n = per * nodes
    values = st.floats(-1.2, 1.2, allow_nan=False).map(lambda v: round(v, 2))
    A = np.zeros((n, n))
    for i in range(nodes):
        block = np.array(draw(st.lists(values, min_size=per * per, max_size=per * per))).reshape(per, per)
        A[i * per:(i + 1) * per, i * per:(i + 1) * per] = block
    for u, v in graph.edges:
        A[u * per + draw(st.integers(0, per - 1)), v * per + draw(st.integers(0, per - 1))] = draw(values)
    actuated = sorted(draw(st.sets(st.integers(0, nodes - 1), min_size=1, max_size=nodes)))
    B = np.zeros((n, len(actuated)))
    for p, node in enumerate(actuated):
        B[node * per + draw(st.integers(0, per - 1)), p] = 1.0
    plant = Plant(A=sp.csr_array(A), B=sp.csr_array(B), state_node=np.repeat(np.arange(nodes), per),
                  actuator_node=np.array(actuated), topology=graph)
    problem = SynthesisProblem(locality=draw(st.integers(0, 2)), comm_speed=1, horizon=draw(st.integers(2, 5)),
                               fir=draw(st.booleans()), sense_delay=draw(st.integers(0, 1)), input_weight=1.0)
    return plant, problem


def _verdict(plant, problem, solver):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            return synthesize(plant, problem, RunSettings(solver=solver, lqr_reference=False))
    except InfeasibleError:
        return None


@settings(max_examples=budget(200), deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(_small_problems())
def test_default_solver_and_cvxpy_agree_on_random_rank_deficient_plants(case):
    plant, problem = case
    default, reference = _verdict(plant, problem, "auto"), _verdict(plant, problem, "cvxpy")
    assert (default is None) == (reference is None), "the two solvers disagree on feasibility"
    if default is not None:
        assert default.h2_cost == pytest.approx(reference.h2_cost, rel=1e-8, abs=1e-12)


# ---------------------------------------------------------------- ill-scaled input, huge delays, cvxpy notes

@pytest.mark.parametrize("radius", [1e5, 1e6])
def test_ill_scaled_input_is_never_called_infeasible(radius):
    # the largest spectral radius the plant accepts, over T = 10 steps: 1e50 .. 1e60 of growth
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no raw numpy RuntimeWarning either
        try:
            synthesize(ring(spectral_radius=radius), SynthesisProblem(locality=2, comm_speed=1, horizon=10),
                       RunSettings(lqr_reference=False))
        except InfeasibleError as exc:  # pragma: no cover - the failure this test guards against
            pytest.fail(f"ill-scaled input called infeasible: {exc}")
        except SolverError as exc:
            assert "numerical failure" in str(exc) and "d = none" not in str(exc)


def test_the_delays_the_diagnosis_tries_are_bounded_whatever_the_delay():
    from mesocircuit.synthesis.relaxations import MAX_DELAY_TRIES, shorter_delays

    for delay, horizon in ((10**9, 20), (10**9, 10**6), (21, 20), (3, 20)):
        values = shorter_delays(delay, horizon)
        assert 1 <= len(values) <= MAX_DELAY_TRIES and values[-1] == 0
        assert values == sorted(set(values), reverse=True) and values[0] == min(delay - 1, horizon)


@pytest.mark.parametrize("delay", ["act_delay", "sense_delay"])
def test_the_diagnosis_of_a_long_delay_tries_a_bounded_set_of_shorter_ones(delay):
    # the longest delay the problem accepts (a, s <= T); shorter_delays bounds any longer one the same way
    horizon = 40
    with pytest.raises(InfeasibleError) as info:
        synthesize(ring(), SynthesisProblem(locality=2, comm_speed=1, horizon=horizon, **{delay: horizon}),
                   RunSettings(lqr_reference=False))
    tried = [r for r in info.value.diagnosis.tried if r.parameter == delay]
    assert 1 <= len(tried) <= 8 and all(r.value < horizon for r in tried)


def test_cvxpy_status_and_warnings_become_notes_on_the_maps():
    plant = oscillator_graph(29)
    problem = SynthesisProblem(locality=3, comm_speed=1, horizon=10, fir=True, input_weight=1.0)
    maps = _quiet_cvxpy(plant, problem)  # raises if a warning escapes
    assert maps.status in ("optimal", "optimal_inaccurate")
    if maps.status != "optimal":
        assert any(maps.status in note for note in maps.notes)
