"""The output-feedback ADMM (synthesis/outfb/admm.py): it reaches the exact sparse-KKT optimum on small
plants of every kind (homogeneous and jittered rings, a multi-state chain, partial sensing, FIR and
truncated), says how it converged, shares local factorizations only where the local problems are
really identical, and reports infeasibility like the exact path."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.core.errors import InfeasibleError
from mesocircuit.synthesis import Plant, SynthesisProblem, ring
from mesocircuit.synthesis.outfb import dispatch
from mesocircuit.synthesis.outfb.admm import STOPPING_RULE, solve_admm
from mesocircuit.synthesis.outfb import Measurement, assemble, measurement, supports, synthesize_output_feedback
from mesocircuit.synthesis.weights import weight_matrices
from mesocircuit.synthesis.swing import swing_plant

REL = 1e-6   # the bar: the scalable answer equals the exact path to 1e-6 relative


def _paper_problem(d=2, **changes):
    base = dict(horizon=20, locality=d, comm_speed=1, act_delay=0, fir=False, state_weight=1.0, input_weight=1e-6)
    base.update(changes)
    return SynthesisProblem(**base)


def _doubly_stochastic_chain(n):
    """SLSpy's output_fdbk_example plant (rho = 1, alpha = 0.2), every state actuated."""
    A = np.diag(np.full(n, 0.6)) + np.diag(np.full(n - 1, 0.2), 1) + np.diag(np.full(n - 1, 0.2), -1)
    A[0, 0] = A[-1, -1] = 0.8
    return Plant(A=A, B=np.eye(n), state_node=np.arange(n), actuator_node=np.arange(n), topology=nx.path_graph(n))


def _angle_sensors(plant):
    """Only the angle (first state of each bus) of a swing plant is measured."""
    states = np.flatnonzero(np.r_[True, plant.state_node[1:] != plant.state_node[:-1]])
    C = sp.csr_array((np.ones(states.size), (np.arange(states.size), states)), shape=(states.size, plant.n_states))
    return Measurement(C=C, sensor_node=plant.state_node[states], sigma_v=0.1, sensed="angles")


def _compare(plant, problem, meas):
    admm = synthesize_output_feedback(plant, problem, meas, solver="admm", reference=False)
    exact = synthesize_output_feedback(plant, problem, meas, solver="sparse", reference=False)
    return admm, exact


def _assert_same(admm, exact):
    assert admm.solver == "admm" and exact.solver != "admm"
    assert abs(admm.h2_cost - exact.h2_cost) <= REL * exact.h2_cost
    scale = max(1.0, max(abs(sp.hstack(getattr(exact, f), format="csr")).max() for f in "RNML"))
    for f in "RNML":
        diff = sp.hstack(getattr(admm, f), format="csr") - sp.hstack(getattr(exact, f), format="csr")
        assert abs(diff).max() <= REL * scale
    # the ADMM's answer meets section 9 itself (it is the column copy: the row equations to the consensus)
    assert admm.feasibility_residual.max() <= 1e-8


@pytest.mark.parametrize("n", [8, 40])
def test_ring_equals_exact_path(n):
    plant = ring(n=n)
    _assert_same(*_compare(plant, _paper_problem(2), measurement(plant, "all", sigma_v=0.1)))


def test_ring_without_measurement_noise_equals_exact_path():
    """sigma_v = 0: N and L carry no cost (the objective is only positive semidefinite)."""
    plant = ring(n=12)
    admm, exact = _compare(plant, _paper_problem(2), measurement(plant, "all", sigma_v=0.0))
    assert abs(admm.h2_cost - exact.h2_cost) <= REL * exact.h2_cost


def test_partially_sensed_ring_equals_exact_path():
    plant = ring(n=24)
    _assert_same(*_compare(plant, _paper_problem(3), measurement(plant, "even", sigma_v=0.1)))


def test_jittered_ring_equals_exact_path():
    plant = ring(n=16, jitter=0.1, seed=3)
    admm, exact = _compare(plant, _paper_problem(2), measurement(plant, "all", sigma_v=0.1))
    _assert_same(admm, exact)
    # every local problem differs: one class (one factorization) per local problem
    report = admm.convergence
    assert report.classes == report.units


def test_multi_state_chain_with_angle_sensors_equals_exact_path():
    """A swing chain (angle and frequency per bus), only angles measured, every bus actuated."""
    plant = swing_plant(nx.path_graph(6), inertia=1.0, damping=0.5)
    problem = _paper_problem(3, horizon=12, input_weight=1e-2)
    _assert_same(*_compare(plant, problem, _angle_sensors(plant)))


def test_fir_without_locality_equals_exact_path():
    """SLSpy's output-feedback example setting: FIR T = 20, no locality, every state sensed."""
    plant = _doubly_stochastic_chain(6)
    problem = SynthesisProblem(horizon=20, locality=None, comm_speed=None, fir=True, input_weight=1.0)
    _assert_same(*_compare(plant, problem, measurement(plant, "all", sigma_v=0.1)))


def test_convergence_report_says_what_converged_to_what():
    plant = ring(n=20)
    maps = synthesize_output_feedback(plant, _paper_problem(2), measurement(plant, "all", sigma_v=0.1), solver="admm")
    report = maps.convergence
    assert report.converged and report.iterations == maps.iterations == len(report.history)
    assert report.primal_residual <= report.tol and report.dual_residual <= report.tol
    assert report.history[0] > 1e3 * report.history[-1]       # it iterated, from far away
    assert report.stopping_rule == STOPPING_RULE
    assert "ADMM converged" in maps.notes[0] and "classes" in maps.notes[0]


def test_homogeneous_ring_shares_local_factorizations_independently_of_size():
    """On the paper's ring the local problems repeat with period 2 (actuators at even nodes), so the
    number of distinct ones (classes) does not grow with n; a jittered ring has none alike."""
    problem = _paper_problem(2)
    counts = {}
    for n in (24, 48):
        plant = ring(n=n)
        meas = measurement(plant, "all", sigma_v=0.1)
        Q, Ru = weight_matrices(plant, problem)
        qp = assemble(plant, problem, meas, supports(plant, problem, meas), Q, Ru)
        _, report = solve_admm(qp, max_iter=1)
        counts[n] = report
    assert counts[24].classes == counts[48].classes
    assert counts[48].units["column"] == 2 * counts[24].units["column"]
    assert counts[48].classes["column"] < counts[48].units["column"] // 4


def test_infeasible_problem_is_diagnosed_as_by_the_exact_path():
    plant = ring()
    meas = measurement(plant, "even", sigma_v=0.1)
    with pytest.raises(InfeasibleError) as info:
        synthesize_output_feedback(plant, _paper_problem(2), meas, solver="admm", reference=False)
    assert info.value.diagnosis.cause == "sensing"
    assert "(checked: feasible)" in str(info.value)


def test_auto_takes_the_admm_above_its_threshold(monkeypatch):
    plant = ring(n=40)   # large enough that most local problems are shared (16 classes of 80 columns)
    meas = measurement(plant, "all", sigma_v=0.1)
    small = synthesize_output_feedback(plant, _paper_problem(2), meas, reference=False)
    monkeypatch.setattr(dispatch, "ADMM_MIN_VARS", 1)
    large = synthesize_output_feedback(plant, _paper_problem(2), meas, reference=False)
    assert small.solver != "admm" and large.solver == "admm" and large.convergence is not None
    assert abs(large.h2_cost - small.h2_cost) <= REL * small.h2_cost


def test_auto_leaves_jittered_plants_to_the_exact_path(monkeypatch):
    """No two local problems alike: no factorization is shared and the ADMM's tail is slow, so "auto"
    solves exactly; "admm" asked by name still runs (and agrees, test above)."""
    monkeypatch.setattr(dispatch, "ADMM_MIN_VARS", 1)
    plant = ring(n=12, jitter=0.1, seed=2)
    maps = synthesize_output_feedback(plant, _paper_problem(2), measurement(plant, "all", sigma_v=0.1),
                                      reference=False)
    assert maps.solver != "admm" and maps.convergence is None


def test_auto_takes_the_admm_on_a_jittered_plant_above_the_exact_paths_reach(monkeypatch):
    """A jittered ring (5 % random weights, no two local problems alike) beyond the size where the exact
    path fits: "auto" solves it by the ADMM (no fallback) and the cost equals the exact path's to 1e-6
    relative, within the ADMM's own stopping rule."""
    monkeypatch.setattr(dispatch, "ADMM_MIN_VARS", 1)
    monkeypatch.setattr(dispatch, "ADMM_EXACT_MAX_VARS", 1)
    plant = ring(n=24, jitter=0.05, seed=4)
    meas = measurement(plant, "all", sigma_v=0.1)
    admm = synthesize_output_feedback(plant, _paper_problem(2), meas, reference=False)
    exact = synthesize_output_feedback(plant, _paper_problem(2), meas, solver="sparse", reference=False)
    report = admm.convergence
    assert admm.solver == "admm" and report is not None and report.converged
    assert report.classes == report.units                    # really jittered: nothing shared
    assert report.primal_residual <= report.tol and report.dual_residual <= report.tol
    assert abs(admm.h2_cost - exact.h2_cost) <= REL * exact.h2_cost
    assert admm.feasibility_residual.max() <= 1e-6


def test_local_null_spaces_from_qr_equal_the_svd_ones_and_rank_deficient_members_keep_the_svd():
    """A batch of local constraint matrices, some of full row rank (QR null space) and some with a repeated
    equation (SVD): every member's projector onto its null space, and its minimum-norm solution of Mx x = e,
    equal the full-SVD ones to round-off; an inconsistent member raises LocalInfeasible."""
    from mesocircuit.synthesis.outfb.admm_local import LocalInfeasible, _null_space

    rng = np.random.default_rng(3)
    Mx = rng.standard_normal((6, 5, 9))
    Mx[4, 3] = Mx[4, 1]                       # a redundant equation: rank 4
    Mx[5, 2] = 2.0 * Mx[5, 0] - Mx[5, 4]      # another combination: rank 4
    e = np.einsum("bij,bj->bi", Mx, rng.standard_normal((6, 9)))   # consistent right-hand sides
    N, eta0 = _null_space(Mx, e)
    for b in range(Mx.shape[0]):
        pinv = np.linalg.pinv(Mx[b], rcond=1e-11)
        assert np.allclose(N[b].T @ N[b], np.eye(9) - pinv @ Mx[b], atol=1e-12)
        assert np.allclose(eta0[b], pinv @ e[b], atol=1e-12)
    bad = e.copy()
    bad[5, 2] += 1.0                          # the combination no longer holds on the right-hand side
    with pytest.raises(LocalInfeasible):
        _null_space(Mx, bad)
