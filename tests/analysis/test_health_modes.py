"""The implemented loop's radius through Fourier modes (linalg/fourier_modes.py): equal to the dense companion
where that still runs, exact (not bracketed) where it does not, equal to the executed loop's growth, and refused
(with the reason, the bracket reported as before) when the kept gains or the plant break the symmetry."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from _growth import executed_growth
from mesocircuit.analysis.health import numerical_health
from mesocircuit.linalg import companion as companion_module
from mesocircuit.linalg.companion import COMPANION_DENSE_LIMIT, companion_radius_of, feasibility_defects
from mesocircuit.linalg.fourier_modes import SYMMETRY_TOL, modal_companion_radius
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.realizations import read_gains
from mesocircuit.realizations.output_feedback import REALIZATION, measurement_of_graph, outfb_health
from mesocircuit.realizations.output_feedback_loop import loop_polynomial
from mesocircuit.synthesis import SynthesisProblem, grid, ring, synthesize
from mesocircuit.synthesis.controllability import uncontrollable_modes
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

T = 20


def _outfb_graph(plant):
    problem = SynthesisProblem(horizon=T, locality=2, comm_speed=1, act_delay=0, fir=False)
    maps = synthesize_output_feedback(plant, problem, measurement(plant, "all", sigma_v=0.1))
    return compile_maps(maps).graph


def _outfb_loop(graph):
    C, _ = measurement_of_graph(graph)
    D = loop_polynomial(graph.plant.A, graph.plant.B, C, REALIZATION.read_gains(graph), T)
    return D, np.r_[graph.plant.state_node, graph.plant.state_node]


def _psi_loop(graph, horizon):
    plant = graph.plant
    gains = read_gains(graph)
    R = gains.elements(0, horizon + 1, plant.n_states, plant.n_states)
    M = gains.elements(1, horizon + 1, plant.n_inputs, plant.n_states)
    return feasibility_defects(plant.A, plant.B, R, M, horizon)


def _sls_graph(plant, horizon=T, realization="patch", tol=1e-10):
    problem = SynthesisProblem(method="sls", horizon=horizon, locality=2, comm_speed=1, act_delay=0, fir=False)
    return compile_maps(synthesize(plant, problem), tol=tol, realization=realization).graph


def _uncontrollable(graph) -> float:
    """The paper ring's uncontrollable mode (a + 2a cos(pi/2))/3 = a/3, at every n divisible by 4; found on
    the 16-node member (the dense analysis is cubic in n)."""
    assert graph.plant.n_nodes % 4 == 0
    return max(abs(lam) for lam in uncontrollable_modes(ring(16)))


@pytest.fixture(scope="module")
def outfb64():
    graph = _outfb_graph(ring(64))
    return graph, *_outfb_loop(graph)


def _cells(D, owner):
    L = np.zeros(owner.size, dtype=np.int64)
    for k, d in enumerate(D, start=1):
        if d.nnz:
            np.maximum.at(L, sp.coo_array(d).col, k)
    return int(L.sum())


def test_fourier_radius_equals_the_dense_companion_on_the_16_node_outfb_ring():
    graph = _outfb_graph(ring(16))
    D, owner = _outfb_loop(graph)
    assert _cells(D, owner) <= COMPANION_DENSE_LIMIT           # the dense companion still runs here
    dense = companion_radius_of(D)
    assert dense.exact
    modal = modal_companion_radius(D, graph.plant, owner)
    assert modal.radius is not None, modal.reason
    assert modal.radius == pytest.approx(dense.value, rel=1e-9)
    assert modal.modes == 8 and modal.solved == 5               # 16 nodes in 2-node cells; conjugates paired
    assert modal.asymmetry <= SYMMETRY_TOL


@pytest.mark.parametrize("plant", [ring(16), grid(4, 4, periodic=True, actuated="all")], ids=["ring", "torus"])
def test_fourier_radius_equals_the_dense_companion_of_a_truncated_state_feedback_design(plant):
    # a coarse tolerance drops gains: the kept R, M violate feasibility below T, so many D_k are nonzero
    graph = _sls_graph(plant, tol=1e-6)
    D = _psi_loop(graph, T)
    assert sum(d.nnz > 0 for d in D[:-1]) >= 1
    dense = companion_radius_of(D)
    modal = modal_companion_radius(D, graph.plant)
    assert modal.radius is not None, modal.reason
    assert dense.exact and modal.radius == pytest.approx(dense.value, rel=1e-9)


def test_64_node_outfb_health_is_exact_and_is_the_executed_growth(outfb64):
    graph, D, owner = outfb64
    assert _cells(D, owner) > COMPANION_DENSE_LIMIT             # the old path only bracketed it
    h = outfb_health(graph)
    assert h.exact and h.stable is True
    assert h.bounds == (h.spectral_radius, h.spectral_radius)
    assert "Fourier modes" in h.note and "2-node shift" in h.note
    # executing graph + plant: the growth per step tends to rho; its own accuracy here is ~1.5e-3 (the top
    # modes' radii cluster within that), the old bracket's value 1.36 is off by a factor 2
    assert executed_growth(graph, 400) == pytest.approx(h.spectral_radius, rel=5e-3)


@pytest.fixture()
def outfb16_large_path(monkeypatch):
    """The 16-node outfb ring with the dense companion limit lowered below its 640 cells, so that health
    takes the path of a large loop (Fourier modes, else the bracket) in well under a second."""
    monkeypatch.setattr(companion_module, "COMPANION_DENSE_LIMIT", 100)
    graph = _outfb_graph(ring(16))
    return graph, *_outfb_loop(graph)


def test_the_large_path_takes_the_fourier_modes_and_equals_the_dense_value(outfb16_large_path):
    graph, D, owner = outfb16_large_path
    h = outfb_health(graph)
    assert h.exact and "Fourier modes" in h.note
    companion_module.COMPANION_DENSE_LIMIT = 10 ** 4        # restored by monkeypatch
    dense = outfb_health(graph)
    assert "Fourier" not in dense.note and dense.exact
    assert h.spectral_radius == pytest.approx(dense.spectral_radius, rel=1e-9)


def test_gains_that_break_the_symmetry_fall_back_and_say_so(outfb16_large_path):
    graph, D, owner = outfb16_large_path
    scale = max(float(abs(d).max()) for d in D)
    broken = [d.copy() for d in D]
    c = sp.coo_array(broken[0])
    bump = sp.csr_array(([1e-6 * scale], ([int(c.row[0])], [int(c.col[0])])), shape=c.shape)
    broken[0] = sp.csr_array(broken[0] + bump)       # one gain of one node differs from its images'
    modal = modal_companion_radius(broken, graph.plant, owner)
    assert modal.radius is None and "break the 2-node shift" in modal.reason
    cells = graph.plant.n_nodes // 2
    assert modal.asymmetry == pytest.approx(1e-6 * (1 - 1 / cells), rel=1e-3)
    rho = companion_radius_of(broken, plant=graph.plant, owner=owner)
    assert "break the 2-node shift" in rho.note and "Fourier modes" not in rho.note
    assert rho.lower <= rho.value <= rho.upper


def test_a_plant_that_is_not_shift_invariant_falls_back_and_says_so(monkeypatch):
    monkeypatch.setattr(companion_module, "COMPANION_DENSE_LIMIT", 100)
    graph = _outfb_graph(ring(16, jitter=0.05))
    h = outfb_health(graph)
    assert "not invariant under a node translation" in h.note and "Fourier modes" not in h.note
    assert h.bounds[0] <= h.spectral_radius <= h.bounds[1]


@pytest.mark.parametrize("realization", ["wires", "broadcast"])
def test_state_feedback_realizations_keeping_many_D_k_are_exact_on_a_large_ring(realization):
    graph = _sls_graph(ring(256), realization=realization)
    D = _psi_loop(graph, T)
    assert sum(d.nnz > 0 for d in D[:-1]) >= 1 and _cells(D, graph.plant.state_node) > COMPANION_DENSE_LIMIT
    h = numerical_health(graph)
    assert h.exact and h.bounds == (h.spectral_radius, h.spectral_radius) and "Fourier modes" in h.note
    # the paper ring's uncontrollable mode (an eigenvalue of A no controller moves) dominates the loop
    assert h.spectral_radius == pytest.approx(_uncontrollable(graph), rel=1e-9)


def test_delta_T_of_a_large_truncated_ring_is_exact():
    graph = _sls_graph(ring(512), horizon=8, realization="wires")
    h = numerical_health(graph)
    assert h.exact and h.note.startswith("rho(Delta_T)^(1/8)") and "Fourier modes" in h.note
    assert h.spectral_radius == pytest.approx(_uncontrollable(graph), rel=1e-9)
