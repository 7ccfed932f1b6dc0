"""Multi-state nodes end to end (DESIGN.md sections 2 and 5) on a 6-bus swing network, two states
(angle, frequency) per bus: synthesis on both solver paths, the compiled graph's execution, pathway
counts and per-node memory recounted by hand from the maps, and a DOT cluster per node."""

import networkx as nx
import numpy as np
import pytest

from mesocircuit.analysis import analyze
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.graph import simulate_batch
from mesocircuit.graph.export_dot import to_dot
from mesocircuit.synthesis import RunSettings, SynthesisProblem, comm_latency, synthesize
from mesocircuit.synthesis.swing import swing_plant

from _tolerance import maps_tol

N_BUSES = 6
GENERATORS = [0, 2, 4]
PROBLEM = SynthesisProblem(locality=2, comm_speed=1, horizon=10)


@pytest.fixture(scope="module")
def plant():
    rng = np.random.default_rng(11)
    return swing_plant(nx.cycle_graph(N_BUSES), inertia=rng.uniform(2, 6, N_BUSES),
                       damping=rng.uniform(0.5, 1.5, N_BUSES), dt=0.2, generators=GENERATORS)


@pytest.fixture(scope="module")
def solved(plant):
    maps = synthesize(plant, PROBLEM)
    compiled = compile_maps(maps)
    return maps, compiled, analyze(compiled.graph)


def test_plant_has_two_states_per_node(plant):
    assert plant.n_states == 2 * N_BUSES and plant.n_nodes == N_BUSES
    assert np.bincount(plant.state_node).tolist() == [2] * N_BUSES


def test_columnwise_cost_equals_cvxpy_clarabel(plant, solved):
    maps, _, _ = solved
    mono = synthesize(plant, PROBLEM, RunSettings(solver="cvxpy"))
    assert abs(mono.h2_cost - maps.h2_cost) <= 1e-6 * max(1.0, maps.h2_cost)
    assert maps.feasibility_residual.max() <= maps_tol(maps, rel=1e-8)


def test_executing_the_compiled_graph_reproduces_R_and_M(solved):
    maps, _, _ = solved
    graph = compile_maps(maps, tol=0.0).graph
    n, T = maps.n_states, maps.horizon
    w = np.zeros((n, T + 1, n))
    w[np.arange(n), 0, np.arange(n)] = 1.0
    trace = simulate_batch(graph, w)
    R, M = maps.dense_R(), maps.dense_M()
    tol = maps_tol(maps)
    for k in range(T + 1):
        assert np.abs(trace.x[:, k, :].T - R[k]).max() <= tol
        assert np.abs(trace.u[:, k, :].T - M[k]).max() <= tol


def _reads(maps, compiled):
    """(reader node, source state, lag) of every gain the compiler keeps, from the maps alone."""
    plant = maps.plant
    cut = compiled.tol * compiled.max_gain
    out = []
    for k in range(1, maps.horizon + 1):
        for which, mat in (("M", maps.M[k]), ("R", maps.R[k] if k >= 2 else None)):
            if mat is None:
                continue
            rows, cols = mat.nonzero()
            vals = np.asarray(mat[rows, cols]).ravel()
            for r, c, v in zip(rows, cols, vals):
                if abs(v) > cut:
                    node = plant.actuator_node[r] if which == "M" else plant.state_node[r]
                    out.append((which, int(node), int(c), k - 1))
    return out


def test_pathway_counts_are_per_node_as_counted_by_hand(solved):
    maps, compiled, report = solved
    plant = maps.plant
    reads = _reads(maps, compiled)
    forward = {node for which, node, _, _ in reads if which == "M"}
    predictive = {node for which, node, _, _ in reads if which == "R"}
    comm = {(int(plant.state_node[j]), i) for _, i, j, _ in reads
            if plant.state_node[j] != i and plant.state_node[j] in predictive}
    realized = report.pathways.realized
    assert realized["forward"] == len(forward) == len(GENERATORS)
    assert realized["predictive_ifp"] == len(predictive) == N_BUSES
    assert realized["communicative_ifp"] == len(comm)


def test_memory_per_node_is_the_hand_count(solved):
    maps, compiled, report = solved
    plant = maps.plant
    dist = dict(nx.all_pairs_shortest_path_length(plant.topology))
    longest = {}
    for _, node, j, lag in _reads(maps, compiled):
        longest[node, j] = max(longest.get((node, j), -1), lag)
    cells = np.zeros(N_BUSES, dtype=int)
    for (node, j), lag in longest.items():
        lam = int(comm_latency(dist[node][int(plant.state_node[j])], 1, 0))
        cells[node] += max(0, lag - lam)  # lags lambda + 1 .. the largest read (DESIGN.md section 5)
    assert report.memory.cells_per_node.tolist() == cells.tolist()


def test_dot_has_one_cluster_per_node_with_all_its_states(solved):
    _, compiled, _ = solved
    network = to_dot(compiled.graph).source
    assert network.count("subgraph cluster_node_") == N_BUSES
    view = to_dot(compiled.graph, node=2).source
    start = view.index("subgraph cluster_node_2 {")
    cluster = view[start:view.index("\t}", start)]
    for state in (4, 5):  # bus 2 holds the angle x4 and the frequency x5
        assert f'tooltip="n2.sensor x{state}"' in cluster


def test_the_swing_grid_example_file_is_what_its_script_builds():
    import importlib

    from mesocircuit.spec import load_spec

    script = importlib.import_module("mesocircuit.examples.swing_grid")
    built = script.build()
    spec = load_spec(script.SPEC)
    loaded = spec.plant
    assert loaded.n_nodes == 30 and loaded.n_states == 60 and loaded.n_inputs == len(script.GENERATORS)
    assert (loaded.A != built.A).nnz == 0 and (loaded.B != built.B).nnz == 0
    assert loaded.state_node.tolist() == built.state_node.tolist()
    assert loaded.actuator_node.tolist() == script.GENERATORS
    assert nx.is_connected(loaded.topology) and loaded.node_labels[:2] == ("bus0", "bus1")


@pytest.fixture(scope="module")
def swing_spec(plant, tmp_path_factory):
    from mesocircuit.spec import spec_from_options
    from mesocircuit.io.plant_files import save_plant_npz

    path = tmp_path_factory.mktemp("swing") / "swing6.npz"
    save_plant_npz(path, plant.A, plant.B, state_node=plant.state_node)
    return spec_from_options(kind="matrices", file=str(path), locality=2, comm_speed=1, horizon=10)


def test_figures_draw_heat_maps_by_node_and_state(swing_spec):
    from mesocircuit.experiments.paper_figures import figure_data
    from mesocircuit.figures import draw_impulse

    data = figure_data(swing_spec, impulse_node=2, ratio_nodes=8, ratio_spacings=(2,))
    fig = draw_impulse(data)
    x_axis = fig.axes[0]
    labels = [t.get_text() for t in x_axis.get_yticklabels()]
    assert "4@2" in labels and "5@2" in labels  # both states of bus 2, each named with its node
    assert data.impulse["sls"].x.shape[1] == 2 * N_BUSES
    assert "state" in x_axis.get_ylabel() and "node" in x_axis.get_ylabel()


def test_equations_of_a_two_state_node_name_each_state(swing_spec, capsys):
    from mesocircuit.cli import main

    code = main(["compile", "--quiet", "--plant", "matrices", "--matrices", str(swing_spec.values["plant.file"]),
                 "--locality", "2", "--comm-speed", "1", "--horizon", "10", "--equations", "--node", "2"])
    out = capsys.readouterr().out
    assert code == 0
    equations = out[out.index("# node 2"):]
    for state in (4, 5):  # bus 2's angle and frequency each get their delta-hat and x-hat
        assert f"x_{state}(t)" in equations
    assert "u_1(t) =" in equations  # bus 2 holds generator 1
