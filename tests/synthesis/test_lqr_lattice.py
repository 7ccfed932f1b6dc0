"""Tori and other 2-D lattice symmetries: the Fourier LQR reference equals the dense DARE where both run,
the symmetry is found without being told the lattice shape, it is never claimed where it is not there,
rings keep their 1-D shift, and the normalized cost of homogeneous tori does not depend on their size."""

import networkx as nx
import numpy as np
import pytest

from mesocircuit.core.errors import InfeasibleError, InputError
from mesocircuit.spec import spec_from_options
from mesocircuit.synthesis import SynthesisProblem, from_graph, grid, ring, synthesize
from mesocircuit.synthesis.lqr import lqr_gain
from mesocircuit.synthesis.lqr_fourier import fourier_lqr_cost, lqr_reference
from mesocircuit.synthesis.weights import weight_matrices
from mesocircuit.synthesis.swing import swing_plant
from mesocircuit.linalg.symmetry import NodeLattice, cyclic_shift, node_symmetry


def _weights(plant, **kw):
    return weight_matrices(plant, SynthesisProblem(**kw))


def _dense_cost(plant, Q, Ru):
    return float(np.trace(lqr_gain(plant.dense_A(), plant.dense_B(), Q.toarray(), Ru.toarray())[1]))


def _relabeled_torus(rows, cols):
    """networkx's periodic grid with its (r, c) nodes renamed r*cols + c by hand."""
    graph = nx.grid_2d_graph(rows, cols, periodic=True)
    return from_graph(nx.relabel_nodes(graph, {(r, c): r * cols + c for r, c in graph.nodes}),
                      self_weight=1.0, spectral_radius=1.5, name="relabeled")


@pytest.mark.parametrize("plant, lattice", [
    (grid(6, 6, periodic=True, actuated="all"), NodeLattice(6, 6, 1, 1)),
    (grid(4, 8, periodic=True, actuated="all"), NodeLattice(4, 8, 1, 1)),
    (grid(6, 6, periodic=True, actuated="even"), NodeLattice(6, 6, 1, 2)),      # actuators on even columns
    (grid(3, 5, periodic=True, spectral_radius=1.2, actuated="all"), NodeLattice(3, 5, 1, 1)),
    (from_graph(nx.grid_2d_graph(5, 7, periodic=True), self_weight=1.0, spectral_radius=1.5),
     NodeLattice(5, 7, 1, 1)),                                                    # tuple nodes, sorted
    (_relabeled_torus(4, 6), NodeLattice(4, 6, 1, 1)),
    (swing_plant(nx.grid_2d_graph(4, 6, periodic=True), inertia=1.0, damping=0.1),
     NodeLattice(4, 6, 1, 1)),                                                    # 2 states per node
    (swing_plant(nx.grid_2d_graph(4, 6, periodic=True), inertia=1.0, damping=0.1, generators=range(0, 24, 2)),
     NodeLattice(4, 6, 1, 2)),                                                    # cells of 4 states, 1 input
], ids=["6x6", "4x8", "even", "3x5", "from_graph", "relabeled", "swing", "swing-even"])
def test_torus_fourier_reference_equals_the_dense_riccati_solution(plant, lattice):
    Q, Ru = _weights(plant)
    assert node_symmetry(plant, Q, Ru) == lattice
    cost, cells, size = fourier_lqr_cost(plant, Q, Ru, lattice)
    assert cells == plant.n_nodes // lattice.cell_nodes and size * cells == plant.n_states
    assert cost == pytest.approx(_dense_cost(plant, Q, Ru), rel=1e-9)
    ref = lqr_reference(plant, Q, Ru, None)
    assert ref.method == "fourier" and ref.cost == cost
    assert (f"2-D shift ({lattice.row_step}, {lattice.col_step}) of a {lattice.rows} x {lattice.cols} lattice "
            f"({cells} Riccati equations of {size} state") in ref.note


def test_rings_keep_the_one_dimensional_shift():
    for plant, g in ((ring(12, actuated="all"), 1), (ring(8), 2), (ring(30, spectral_radius=0.9, actuated=[0, 10, 20]), 10)):
        Q, Ru = _weights(plant)
        assert node_symmetry(plant, Q, Ru) == NodeLattice(1, plant.n_nodes, 1, g)
        assert cyclic_shift(plant, Q, Ru) == g
        assert f"under the {g}-node shift ({plant.n_nodes // g} Riccati" in lqr_reference(plant, Q, Ru, None).note


@pytest.mark.parametrize("plant", [
    grid(6, 6, periodic=True, actuated="all", jitter=0.01),                   # jittered: no two nodes alike
    grid(6, 6, actuated="all"),                                                # open grid: the border differs
    grid(6, 6, periodic=True, actuated=list(range(1, 36))),                   # one actuator missing
    grid(5, 5, periodic=True, actuated="even"),                               # 25 nodes: "even" is not periodic
], ids=["jittered", "open", "actuators", "odd-size-even"])
def test_no_lattice_symmetry_is_claimed_where_there_is_none(plant):
    Q, Ru = _weights(plant)
    assert node_symmetry(plant, Q, Ru) is None
    ref = lqr_reference(plant, Q, Ru, None)
    assert ref.method == "dense" and ref.cost == pytest.approx(_dense_cost(plant, Q, Ru), rel=1e-12)


@pytest.mark.parametrize("plant", [grid(8, 8, periodic=True, actuated="even"), ring(8, spectral_radius=3.6)],
                         ids=["torus", "ring"])
def test_an_unreachable_unstable_mode_is_refused_like_the_dense_solve(plant):
    # actuators on every second column (node): a mode alternating on the others is unstable and unreachable;
    # the complex Fourier blocks reach it only at round-off level, which must not pass for a huge "cost"
    Q, Ru = _weights(plant)
    with pytest.raises(InfeasibleError, match="stabiliz"):
        _dense_cost(plant, Q, Ru)
    with pytest.raises(InfeasibleError, match="no actuator reaches"):
        lqr_reference(plant, Q, Ru, None)


def test_the_torus_plant_is_a_four_regular_wrapped_grid_with_the_requested_spectral_radius():
    plant = grid(4, 5, periodic=True, spectral_radius=1.3)
    assert plant.name == "torus4x5" and plant.n_nodes == 20
    assert all(degree == 4 for _, degree in plant.topology.degree)
    assert plant.topology.has_edge(4, 0) and plant.topology.has_edge(15, 0)    # (0, 4)-(0, 0), (3, 0)-(0, 0)
    assert nx.is_isomorphic(plant.topology, nx.grid_2d_graph(4, 5, periodic=True))
    assert np.abs(np.linalg.eigvals(plant.dense_A())).max() == pytest.approx(1.3, rel=1e-12)
    assert grid(3, 3, periodic=True, jitter=0.1, seed=2).name == "torus3x3-jitter0.1-seed2"
    for rows, cols in ((2, 5), (1, 4), (6, 2)):
        with pytest.raises(InputError, match="rows, cols >= 3"):
            grid(rows, cols, periodic=True)


def test_the_spec_key_periodic_builds_the_torus():
    spec = spec_from_options(kind="grid", rows=4, cols=6, periodic=True, actuated="all")
    assert spec.plant.name == "torus4x6" and spec.values["plant.periodic"] is True
    assert spec_from_options(kind="grid", rows=4).plant.name == "grid4x4"
    from mesocircuit.core.errors import SpecError

    with pytest.raises(SpecError, match="rows, cols >= 3") as info:
        spec_from_options(kind="grid", rows=2, cols=6, periodic=True)
    assert info.value.key == "plant.periodic"


@pytest.mark.parametrize("input_weight", [1e-6, 1.0], ids=["paper", "costly-inputs"])
def test_normalized_cost_of_homogeneous_tori_does_not_depend_on_their_size(input_weight):
    problem = SynthesisProblem(locality=2, comm_speed=1, horizon=20, input_weight=input_weight)
    small_plant = grid(8, 8, periodic=True, actuated="all")
    small = synthesize(small_plant, problem)
    small_normalized = small.h2_cost / _dense_cost(small_plant, *_weights(small_plant, input_weight=input_weight))
    big = synthesize(grid(20, 20, periodic=True, actuated="all"), problem)
    assert big.lqr_method == "fourier" and "20 x 20 lattice" in big.lqr_note
    assert big.normalized_cost == pytest.approx(small_normalized, abs=1e-3)
    if input_weight == 1.0:  # with costly inputs the 2-hop locality is visibly worse than LQR: a real comparison
        assert small_normalized > 1.0 + 1e-3
