"""Plants: the paper's ring as DESIGN.md describes it, hop distances from the topology graph, and
bad input refused with a message that says what was wrong."""

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import Plant, SynthesisProblem, chain, from_graph, grid, hop_table, parse_actuated, ring, synthesize


def _hops(topology, radius=None) -> np.ndarray:
    """Dense hop matrix from the stored table (hop + 1, 0 = beyond radius) -> hop, -1 = beyond."""
    return hop_table(topology, radius).toarray().astype(int) - 1


# ---------------------------------------------------------------- the paper's ring

def test_paper_ring_has_the_stated_spectral_radius_and_actuators():
    plant = ring()
    A, B = plant.dense_A(), plant.dense_B()
    assert plant.n_states == plant.n_nodes == 8
    assert np.isclose(np.max(np.abs(np.linalg.eigvals(A))), 1.8, rtol=1e-12, atol=0)
    # A = (a/3)(I + ring adjacency): a node couples to itself and its two neighbours, equally
    expected = (1.8 / 3) * (np.eye(8) + nx.to_numpy_array(nx.cycle_graph(8)))
    assert np.allclose(A, expected, rtol=1e-14, atol=0)
    assert plant.actuator_node.tolist() == list(range(0, 8, 2))
    for j, node in enumerate(plant.actuator_node):
        assert B[:, j].tolist() == np.eye(8)[node].tolist()


def test_paper_ring_is_stabilizable_but_not_controllable():
    plant = ring()
    A, B = plant.dense_A(), plant.dense_B()
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(8)])
    assert np.linalg.matrix_rank(ctrb) < 8
    # every uncontrollable mode (PBH) is stable, so the LQR exists
    for lam in np.linalg.eigvals(A):
        if np.linalg.matrix_rank(np.hstack([A - lam * np.eye(8), B]), tol=1e-8) < 8:
            assert abs(lam) < 1


@pytest.mark.parametrize("build, a", [
    (lambda: ring(600, spectral_radius=1.3), 1.3),   # regular graph, large: the exact row-sum path
    (lambda: grid(20, 25, spectral_radius=0.9), 0.9),  # irregular graph, large: Lanczos
    (lambda: chain(5, spectral_radius=2.0), 2.0),
], ids=["ring600", "grid20x25", "chain5"])
def test_spectral_radius_rescaling_is_exact(build, a):
    plant = build()
    assert np.isclose(np.max(np.abs(np.linalg.eigvalsh(plant.dense_A()))), a, rtol=1e-9, atol=0)


def test_hops_come_from_the_topology_not_from_powers_of_A():
    # a path graph with zero diagonal: A^2 has (0, 0) != 0, yet node 0 is 0 hops from itself
    graph = nx.path_graph(4)
    plant = from_graph(graph)
    assert np.all(plant.dense_A().diagonal() == 0)
    hops = _hops(plant.topology)
    assert hops.tolist() == [[abs(i - j) for j in range(4)] for i in range(4)]


def test_ring_hops_wrap_around_and_stop_at_the_radius():
    hops = _hops(ring(10).topology, radius=2)
    for i in range(10):
        for j in range(10):
            true = min(abs(i - j), 10 - abs(i - j))
            assert hops[i, j] == (true if true <= 2 else -1)


def test_grid_nodes_are_row_major_and_hops_are_manhattan():
    plant = grid(3, 4)
    hops = _hops(plant.topology)
    for a in range(12):
        for b in range(12):
            assert hops[a, b] == abs(a // 4 - b // 4) + abs(a % 4 - b % 4)


@pytest.mark.parametrize("build, reference", [
    (lambda: ring(7), lambda: nx.cycle_graph(7)),
    (lambda: chain(5), lambda: nx.path_graph(5)),
    (lambda: grid(3, 4), lambda: nx.convert_node_labels_to_integers(nx.grid_2d_graph(3, 4), ordering="sorted")),
    (lambda: from_graph(nx.Graph([("c", "a"), ("a", "b"), ("b", "b")])), lambda: nx.Graph([(2, 0), (0, 1)])),
])
def test_a_family_plant_reads_its_topology_as_the_networkx_graph_it_names(build, reference):
    """The families keep the topology as an edge array (the compile never builds a graph); reading
    plant.topology gives the graph networkx's generator gives, the same one on every read, and the hop
    tables the plant's adjacency gives are those of that graph."""
    plant, expected = build(), reference()
    graph = plant.topology
    assert isinstance(graph, nx.Graph) and plant.topology is graph
    assert list(graph.nodes) == list(range(plant.n_nodes))
    assert {frozenset(e) for e in graph.edges} == {frozenset(e) for e in expected.edges}
    expected_adjacency = nx.to_scipy_sparse_array(expected, nodelist=range(plant.n_nodes), dtype=np.int8)
    assert (plant.adjacency != expected_adjacency).nnz == 0
    assert (hop_table(graph, None) != hop_table(expected, None)).nnz == 0


def test_ring_and_chain_topologies_list_their_neighbours_in_networkx_order():
    # the viewer's layout and the DOT export walk graph.adj: the order must be the generator's
    assert list(ring(6).topology.adj.items()) == list(nx.cycle_graph(6).adj.items())
    assert list(chain(6).topology.adj.items()) == list(nx.path_graph(6).adj.items())


def test_from_graph_keeps_weights_and_original_labels():
    graph = nx.Graph()
    graph.add_edge("b", "a", weight=0.5)
    graph.add_edge("a", "a", weight=0.25)
    graph.add_edge("b", "c", weight=2.0)
    plant = from_graph(graph, actuated=[1])
    assert plant.node_labels == ("a", "b", "c")
    A = plant.dense_A()
    assert A[0, 1] == A[1, 0] == 0.5 and A[0, 0] == 0.25 and A[1, 2] == 2.0 and A[2, 2] == 0
    assert plant.actuator_node.tolist() == [1]


def test_parse_actuated_names_and_lists():
    assert parse_actuated("even", 7).tolist() == [0, 2, 4, 6]
    assert parse_actuated("odd", 7).tolist() == [1, 3, 5]
    assert parse_actuated("all", 3).tolist() == [0, 1, 2]
    assert parse_actuated("0, 3", 5).tolist() == [0, 3]
    assert parse_actuated([4, 1], 5).tolist() == [4, 1]


def test_multi_state_nodes_keep_the_state_to_node_map():
    # two states per node (e.g. angle and frequency) on a 3-node path, one actuator at node 1
    topo = nx.path_graph(3)
    A = np.kron(np.eye(3), [[1.0, 0.1], [0.0, 1.0]])
    B = np.zeros((6, 1))
    B[3, 0] = 1.0
    plant = Plant(A=A, B=B, state_node=[0, 0, 1, 1, 2, 2], actuator_node=[1], topology=topo)
    assert plant.n_states == 6 and plant.n_nodes == 3 and plant.actuated_nodes.tolist() == [1]


# ---------------------------------------------------------------- bad input

def _path_plant(**changes):
    args = dict(A=np.eye(3), B=np.eye(3)[:, :1], state_node=[0, 1, 2], actuator_node=[0], topology=nx.path_graph(3))
    args.update(changes)
    return Plant(**args)


@pytest.mark.parametrize("changes, words", [
    (dict(B=np.ones((2, 1))), ["B has 2 rows", "3 states"]),
    (dict(A=np.ones((3, 2))), ["A must be square"]),
    (dict(A=np.ones(3)), ["2-D"]),
    (dict(A=np.array([[1, 0, 0], [0, np.nan, 0], [0, 0, 1.0]])), ["A", "NaN or inf", "(1, 1)"]),
    (dict(B=np.array([[np.inf], [0], [0]])), ["B", "NaN or inf"]),
    (dict(B=np.zeros((3, 0))), ["no actuators"]),
    (dict(state_node=[0, 1]), ["state_node has 2 entries", "3 states"]),
    (dict(state_node=[0, 1, 5]), ["state_node", "node 5", "0..2"]),
    (dict(actuator_node=[3]), ["actuator_node", "node 3", "0..2"]),
    (dict(actuator_node=[0, 1]), ["actuator_node has 2 entries"]),
    (dict(topology=nx.Graph()), ["topology is empty"]),
    (dict(state_node=[0, 0, 1]), ["own no state"]),
    (dict(A=sp.csr_array(np.array([[1, 0, 0], [0, 1, 0], [0, 0, np.inf]]))), ["NaN or inf"]),
])
def test_bad_plants_raise_input_errors_that_say_what_is_wrong(changes, words):
    with pytest.raises(InputError) as info:
        _path_plant(**changes)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("build, words", [
    (lambda: ring(2), ["ring nodes", ">= 3"]),
    (lambda: ring(8.5), ["ring nodes", "integer"]),
    (lambda: chain(1), ["chain nodes", ">= 2"]),
    (lambda: grid(0, 3), ["grid rows", ">= 1"]),
    (lambda: grid(1, 1), ["at least 2 nodes"]),
    (lambda: ring(8, spectral_radius=float("nan")), ["spectral radius", "finite"]),
    (lambda: ring(8, actuated=[0, 8]), ["actuated node 8 is out of range", "0..7"]),
    (lambda: ring(8, actuated=[-1]), ["actuated node -1 is out of range"]),
    (lambda: ring(8, actuated=[]), ["actuated set is empty"]),
    (lambda: ring(8, actuated=[2, 2]), ["twice"]),
    (lambda: ring(8, actuated="most"), ["'most' is not understood"]),
    (lambda: from_graph(nx.Graph()), ["non-empty"]),
    (lambda: from_graph(nx.Graph([(0, 1, {"weight": float("inf")})])), ["weight", "finite"]),
    (lambda: from_graph(nx.empty_graph(3), spectral_radius=1.0), ["nilpotent"]),
])
def test_bad_constructor_arguments_raise_input_errors(build, words):
    with pytest.raises(InputError) as info:
        build()
    for word in words:
        assert word in str(info.value)


def test_disconnected_topology_is_refused_only_where_connectivity_is_needed(check_maps):
    graph = nx.Graph([(0, 1), (2, 3)])  # two components
    plant = from_graph(graph, actuated="all", self_weight=1.0, spectral_radius=1.2)
    assert not plant.is_connected()
    with pytest.raises(InputError, match="disconnected .2 components"):
        synthesize(plant, SynthesisProblem(locality=None, horizon=5))
    # with a locality bound nothing needs to cross between the components
    check_maps(synthesize(plant, SynthesisProblem(locality=1, comm_speed=1, horizon=5)))


def test_negative_spectral_radius_is_refused():
    from mesocircuit.core.errors import InputError

    for build in (ring, chain, lambda n, spectral_radius: grid(n, n, spectral_radius=spectral_radius)):
        with pytest.raises(InputError, match="spectral radius must be a finite number >= 0"):
            build(4, spectral_radius=-1.8)


def test_closed_form_perron_roots_match_the_eigenvalues():
    for plant in (chain(9, spectral_radius=1.3), grid(3, 5, spectral_radius=0.9), grid(1, 6, spectral_radius=2.0)):
        rho = np.abs(np.linalg.eigvals(plant.dense_A())).max()
        assert rho == pytest.approx({"chain9": 1.3, "grid3x5": 0.9, "grid1x6": 2.0}[plant.name], abs=1e-12)
