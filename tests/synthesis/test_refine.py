"""Controller refinement (two-step SLS): a cheaper controller (Rc, Mc) for the closed loop a synthesis
returned. Checked against an independent cvxpy formulation written from the paper's equations (matrix
variables, the convolution written out step by step), and through the compiler: the compiled circuit
realizes the refined controller, and its health is the refined loop's."""

import math

import cvxpy as cp
import numpy as np
import pytest

import mesocircuit as mc
from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import SynthesisProblem, synthesize
from mesocircuit.synthesis.refine import RefineProblem, controller_closed_loop, refine_controller


def _chain(n=4, actuated=(0, 2), a=0.6):
    A = a * (np.eye(n) + 0.5 * (np.eye(n, k=1) + np.eye(n, k=-1)))
    B = np.zeros((n, len(actuated)))
    B[list(actuated), range(len(actuated))] = 1.0
    return mc.plant_from_matrices(A, B, actuator_node=list(actuated), name="chain", dt=1.0)


def _dbl_stoch_chain():
    """The toolbox's refinement example: doubly stochastic chain, 10 states, alpha 0.4, rho 1, actuator
    density 0.3 (actuators at states 3, 6, 10 in the toolbox's 1-based numbering)."""
    n, alpha = 10, 0.4
    A = (1 - 2 * alpha) * np.eye(n) + alpha * (np.eye(n, k=1) + np.eye(n, k=-1))
    A[0, 0] += alpha
    A[-1, -1] += alpha
    B = np.zeros((n, 3))
    B[[2, 5, 9], [0, 1, 2]] = 1.0
    return mc.plant_from_matrices(A, B, actuator_node=[2, 5, 9], name="dbl_stoch_chain", dt=1.0)


def _independent(plant, target, Tc, objective, w_eq, w_stab):
    """The refinement program written from the paper: R * Phi = Rc, M * Phi = Mc with
    Phi = (zI - A) Rc - B Mc, every entry free (no locality), Rc(1) = I."""
    A, B = plant.dense_A(), plant.dense_B()
    n, m, T = plant.n_states, plant.n_inputs, target.horizon
    R = [r.toarray() for r in target.R]
    M = [x.toarray() for x in target.M]
    Rc = {1: np.eye(n)}
    Rc.update({k: cp.Variable((n, n)) for k in range(2, Tc + 1)})
    Mc = {k: cp.Variable((m, n)) for k in range(1, Tc + 1)}
    zero_n = np.zeros((n, n))
    Phi = {1: np.eye(n)}
    for k in range(2, Tc + 2):
        Phi[k] = (Rc[k] if k <= Tc else zero_n) - A @ Rc[k - 1] - B @ Mc[k - 1]
    blocks = []
    for i in range(1, T + Tc + 1):
        conv_R = sum(R[i - k + 1] @ Phi[k] for k in range(1, Tc + 2) if 1 <= i - k + 1 <= T)
        conv_M = sum(M[i - k + 1] @ Phi[k] for k in range(1, Tc + 2) if 1 <= i - k + 1 <= T)
        blocks.append(conv_R - (Rc[i] if i <= Tc else 0))
        blocks.append(conv_M - (Mc[i] if i <= Tc else 0))
    equation = cp.norm(cp.hstack([cp.vec(b, order="F") for b in blocks if not isinstance(b, int)]), 2)
    stability = cp.norm(cp.hstack([Phi[k] for k in range(2, Tc + 2)]), "inf")
    if objective == "eps1":
        sparsity = n + sum(cp.sum(cp.abs(Rc[k])) for k in range(2, Tc + 1)) + sum(cp.sum(cp.abs(Mc[k])) for k in Mc)
    else:   # l1: max over k of the largest row sum of Rc(k) and of Mc(k)
        terms = [cp.norm(Rc[k], "inf") for k in range(2, Tc + 1)] + [cp.norm(Mc[k], "inf") for k in Mc] + [1.0]
        sparsity = cp.max(cp.hstack(terms))
    prob = cp.Problem(cp.Minimize(sparsity + w_eq * equation + w_stab * stability))
    prob.solve(solver=cp.CLARABEL)
    return prob.value


@pytest.mark.parametrize("objective", ["eps1", "l1"])
def test_refinement_optimum_equals_an_independent_formulation(objective):
    plant = _chain()
    target = synthesize(plant, SynthesisProblem(method="sls", horizon=6, input_weight=1.0))
    refine = RefineProblem(order=3, objective=objective, equation_weight=2.0, stability_weight=0.5)
    refined = refine_controller(target, refine)
    rec = refined.refine
    ours = rec.objective_value + 2.0 * rec.equation_error + 0.5 * rec.stability_term
    theirs = _independent(plant, target, 3, objective, 2.0, 0.5)
    assert ours == pytest.approx(theirs, rel=1e-5)


def test_closed_loop_of_a_feasible_design_is_the_design():
    plant = _chain(actuated=(0, 1, 2, 3))
    target = synthesize(plant, SynthesisProblem(method="sls", horizon=8, fir=True, input_weight=1.0))
    X, U = controller_closed_loop(plant, target.R, target.M, 12)
    scale = max(np.abs(r.toarray()).max() for r in target.R)
    for k in range(13):
        want_x = target.R[k].toarray() if k <= 8 else 0.0
        want_u = target.M[k].toarray() if k <= 8 else 0.0
        assert np.abs(X[k] - want_x).max() <= 1e-9 * scale
        assert np.abs(U[k] - want_u).max() <= 1e-9 * scale


def test_refining_at_full_order_recovers_the_closed_loop():
    plant = _chain(actuated=(0, 1, 2, 3))
    target = synthesize(plant, SynthesisProblem(method="sls", horizon=8, fir=True, input_weight=1.0))
    refined = refine_controller(target, RefineProblem(order=8, objective="eps1", equation_weight=1e4,
                                                      stability_weight=0.0))
    scale = max(np.abs(r.toarray()).max() for r in target.R)
    assert refined.refine.max_miss <= 1e-4 * scale
    assert refined.normalized_cost == pytest.approx(target.normalized_cost, rel=1e-4)


def test_the_compiled_refined_circuit_realizes_the_refined_controller(paper_spec, paper_maps):
    refined = refine_controller(paper_maps, RefineProblem(order=2, objective="l1", equation_weight=10,
                                                          locality=2, comm_speed=1))
    compiled = mc.compile_maps(refined, tol=paper_spec.compile_tol)
    report = mc.analyze(compiled.graph, compiled.maps)
    assert report.realization.max_error <= 1e-8
    health = mc.numerical_health(compiled.graph)
    assert health.spectral_radius == pytest.approx(refined.refine.internal_radius, abs=1e-6)
    # the same closed loop (to the stated miss) from a circuit a fraction of the size
    target_memory = mc.analyze(mc.compile_maps(paper_maps, tol=paper_spec.compile_tol).graph).memory.total
    assert report.memory.total * 10 < target_memory
    assert refined.normalized_cost <= paper_maps.normalized_cost * 1.01


def test_group_objective_removes_whole_links(paper_spec, paper_maps):
    target = mc.analyze(mc.compile_maps(paper_maps, tol=paper_spec.compile_tol).graph)
    refined = refine_controller(paper_maps, RefineProblem(order=5, objective="group", equation_weight=10,
                                                          locality=2, comm_speed=1))
    report = mc.analyze(mc.compile_maps(refined, tol=paper_spec.compile_tol).graph)
    assert report.pathways.realized["communicative_ifp"] < target.pathways.realized["communicative_ifp"]
    assert refined.refine.internal_radius < 1.0
    assert refined.normalized_cost <= paper_maps.normalized_cost * 1.01


def test_toolbox_example_at_order_two_is_stable_and_sparser():
    plant = _dbl_stoch_chain()
    target = synthesize(plant, SynthesisProblem(method="sls", horizon=20, input_weight=1.0))
    refined = refine_controller(target, RefineProblem(order=2, objective="l1"))
    rec = refined.refine
    target_l1 = sum(np.abs(np.vstack([target.R[k].toarray(), target.M[k].toarray()])).sum(axis=0).max()
                    for k in range(1, 21))
    assert rec.internal_radius < 1.0
    assert math.isfinite(refined.h2_cost) and refined.normalized_cost < 1.01
    assert rec.l1_norm < target_l1 / 2


@pytest.mark.slow
def test_toolbox_example_at_order_twenty():
    plant = _dbl_stoch_chain()
    target = synthesize(plant, SynthesisProblem(method="sls", horizon=20, input_weight=1.0))
    low = refine_controller(target, RefineProblem(order=2, objective="l1")).refine
    full = refine_controller(target, RefineProblem(order=20, objective="l1")).refine
    assert full.internal_radius < 1.0 and low.internal_radius < 1.0
    assert low.l1_norm < full.l1_norm


def test_refine_refuses_bad_input(paper_maps, paper_spec):
    with pytest.raises(InputError, match="order"):
        RefineProblem(order=0)
    with pytest.raises(TypeError, match="integer"):
        RefineProblem(order="2")
    with pytest.raises(InputError, match="objective"):
        RefineProblem(order=2, objective="sparsest")
    with pytest.raises(InputError, match="equation_weight"):
        RefineProblem(order=2, equation_weight=0.0)
    with pytest.raises(TypeError, match="ClosedLoopMaps"):
        refine_controller("maps", RefineProblem(order=2))
    md = synthesize(paper_spec.plant, paper_spec.problem.replace(method="mdesign"), paper_spec.settings)
    with pytest.raises(InputError, match="state-feedback SLS"):
        refine_controller(md, RefineProblem(order=2))
