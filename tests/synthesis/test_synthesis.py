"""Synthesis results a user relies on: the paper's numbers, SLS = LQR without locality, M-Design
against SLS, the FIR diagnosis, and problem parameters refused with a useful message."""

import control
import numpy as np
import pytest

from mesocircuit.core.errors import InfeasibleError, InputError
from mesocircuit.synthesis import RunSettings, SynthesisProblem, chain, grid, ring, synthesize
from mesocircuit.synthesis.lqr import lqr_gain


def _dense(mats) -> np.ndarray:
    return np.stack([m.toarray() for m in mats])


# ---------------------------------------------------------------- the paper's ring

def test_paper_ring_normalized_cost_matches_the_paper(paper_maps):
    # the paper reports J / J_LQR = 1.037 for d = 2, c = 1, T = 20 (truncated)
    assert paper_maps.normalized_cost == pytest.approx(1.037, abs=0.002)
    assert paper_maps.lqr_cost is not None and paper_maps.h2_cost > paper_maps.lqr_cost
    # truncated horizon: the leftover A R(T) + B M(T) is reported, not forced to zero
    assert paper_maps.residual is not None


def test_impulse_at_node_3_moves_only_nodes_2_3_4(paper_maps):
    plant = paper_maps.plant
    x = np.abs(_dense(paper_maps.R)[:, :, 3]).max(axis=0)   # per state, over k
    u = np.abs(_dense(paper_maps.M)[:, :, 3]).max(axis=0)   # per actuator, over k
    moved_states = set(plant.state_node[x > 1e-3 * x.max()].tolist())
    moved_actuators = set(plant.actuator_node[u > 1e-3 * u.max()].tolist())
    assert moved_states | moved_actuators == {2, 3, 4}
    assert 3 in moved_states and moved_actuators <= {2, 4}


def test_paper_ring_with_fir_is_infeasible_and_names_the_uncontrollable_mode(paper_problem):
    plant = ring()
    A, B = plant.dense_A(), plant.dense_B()
    stuck = [lam.real for lam in np.linalg.eigvals(A)
             if np.linalg.matrix_rank(np.hstack([A - lam * np.eye(8), B]), tol=1e-8) < 8]
    assert stuck, "the paper ring should have an uncontrollable mode"
    with pytest.raises(InfeasibleError) as info:
        synthesize(plant, paper_problem(fir=True))
    message = str(info.value)
    assert "uncontrollable" in message
    assert any(f"{lam:.4g}" in message for lam in stuck), message
    assert "drop fir" in message
    assert "fir" in info.value.remedy


def test_fully_actuated_ring_fir_cost_matches_the_peer_number(check_maps):
    # the number a peer computed independently (issue): 14.3186 for d = 2, c = 1, FIR, T = 10, R_u = I
    maps = check_maps(synthesize(ring(actuated="all"), SynthesisProblem(
        method="sls", locality=2, comm_speed=1, fir=True, horizon=10, state_weight=1.0, input_weight=1.0)))
    assert maps.h2_cost == pytest.approx(14.3186, abs=1e-4)
    assert maps.residual is None and maps.residual_norm == 0.0
    # FIR: the response really ends at T, and the feasibility check covers that last equation
    assert maps.feasibility_residual.size == maps.problem.T + 1


# ---------------------------------------------------------------- SLS against LQR

def test_without_locality_sls_equals_lqr(check_maps):
    maps = check_maps(synthesize(ring(), SynthesisProblem(method="sls", locality=None, comm_speed=None,
                                                          horizon=30, input_weight=1e-6)))
    assert maps.h2_cost == pytest.approx(maps.lqr_cost, rel=1e-3)


def test_lqr_gain_agrees_with_python_control():
    plant = ring()
    A, B = plant.dense_A(), plant.dense_B()
    Q, Ru = np.eye(8), 1e-6 * np.eye(4)
    K, X = lqr_gain(A, B, Q, Ru)
    K_control, S, _ = control.dlqr(A, B, Q, Ru)
    # ours is u = K x, python-control's is u = -K x
    assert np.allclose(K, -K_control, rtol=1e-8, atol=1e-8 * np.abs(K).max())
    assert np.allclose(X, S, rtol=1e-8)


def test_lqr_maps_are_the_closed_loop_impulse_response(check_maps):
    plant = ring()
    maps = check_maps(synthesize(plant, SynthesisProblem(method="lqr", horizon=15, input_weight=1e-6)))
    Acl = plant.dense_A() + plant.dense_B() @ maps.K
    R, M = _dense(maps.R), _dense(maps.M)
    for k in range(1, 15):
        assert np.allclose(R[k + 1], Acl @ R[k], atol=1e-12)
        assert np.allclose(M[k], maps.K @ R[k], atol=1e-12)
    # the cost of the gain summed over its (decaying) impulse response is the Riccati value trace(X)
    truncated = np.sum(R ** 2) + 1e-6 * np.sum(M ** 2)
    assert truncated == pytest.approx(maps.lqr_cost, rel=1e-4)


# ---------------------------------------------------------------- M-Design against SLS

@pytest.fixture(scope="module")
def design_cases(paper_problem):
    return [(ring(), paper_problem()),
            (chain(7), SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=15, input_weight=1e-6)),
            (grid(3, 3, actuated="all"), SynthesisProblem(method="sls", locality=1, comm_speed=1, horizon=10,
                                                          input_weight=1.0))]


def test_strictly_causal_mdesign_has_the_sls_cost_and_causal_mdesign_never_exceeds_it(design_cases, check_maps):
    for plant, problem in design_cases:
        sls = check_maps(synthesize(plant, problem))
        strict = check_maps(synthesize(plant, problem.replace(method="mdesign", causal=False)))
        causal = check_maps(synthesize(plant, problem.replace(method="mdesign", causal=True)))
        assert strict.h2_cost == pytest.approx(sls.h2_cost, rel=1e-9), plant.name
        assert causal.h2_cost <= sls.h2_cost * (1 + 1e-12), plant.name
        # only causal M-Design may use M(0): it acts on the sensed disturbance at once
        assert strict.M[0].nnz == 0 and sls.M[0].nnz == 0
        assert causal.M[0].nnz > 0


# ---------------------------------------------------------------- supports and delays

def test_support_grows_with_communication_speed_and_stops_at_locality(paper_maps):
    assert paper_maps.radius.tolist() == [min(2, k) for k in range(21)]  # min(d, floor(c k)), d = 2, c = 1
    for k in range(1, paper_maps.problem.T + 1):
        cols_per_row = np.diff(paper_maps.support_R(k).indptr)
        assert cols_per_row.max() == 2 * min(2, k) + 1  # a ring: 2r + 1 nodes within r hops


def test_actuation_delay_keeps_the_first_step_local_without_zeroing_M(check_maps):
    plant = ring(actuated="all")  # actuator p sits at node p
    # c = 2: the information front outruns the physical spread after the delay (see the next test)
    delayed, prompt = (check_maps(synthesize(plant, SynthesisProblem(locality=2, comm_speed=2, act_delay=a,
                                                                     horizon=8, input_weight=1.0)))
                       for a in (1, 0))
    M1_delayed, M1_prompt = delayed.M[1].toarray(), prompt.M[1].toarray()
    # a = 1: at k = 1 only the disturbed node's own actuator knows of the disturbance, and it acts
    assert np.count_nonzero(M1_delayed - np.diag(np.diag(M1_delayed))) == 0
    assert np.all(np.diag(M1_delayed) != 0)
    # a = 0: the neighbours' actuators already act at k = 1
    assert np.count_nonzero(M1_prompt - np.diag(np.diag(M1_prompt))) > 0
    assert delayed.h2_cost > prompt.h2_cost


def test_delay_with_slow_communication_is_infeasible_and_the_remedy_says_so():
    # a = 1, c = 1: the disturbance spreads a hop per step but news of it lags a hop behind, so no
    # finite locality can contain it
    with pytest.raises(InfeasibleError) as info:
        synthesize(ring(actuated="all"), SynthesisProblem(locality=2, comm_speed=1, act_delay=1, horizon=8))
    assert info.value.cause == "front_unreachable_act_delay"
    assert "no finite locality helps" in str(info.value)
    assert "c = 2 (checked: feasible)" in info.value.remedy and "a = 0 (checked: feasible)" in info.value.remedy


def test_too_small_locality_is_reported_as_infeasible_with_a_remedy():
    with pytest.raises(InfeasibleError) as info:
        synthesize(grid(4, 4), SynthesisProblem(locality=2, comm_speed=1, horizon=10))
    assert info.value.cause == "locality" and "d = 3 (checked: feasible)" in info.value.remedy


# ---------------------------------------------------------------- bad problem parameters

@pytest.mark.parametrize("kwargs, words", [
    (dict(locality=-1), ["locality d = -1 is out of range"]),
    (dict(horizon=0), ["horizon T = 0 is out of range"]),
    (dict(horizon=2.0), ["horizon T must be an integer", "write 2"]),
    (dict(comm_speed=0), ["comm_speed c must be > 0"]),
    (dict(comm_speed=-0.5), ["comm_speed c must be > 0"]),
    (dict(comm_speed=float("nan")), ["comm_speed c must be a number"]),
    (dict(act_delay=-1), ["act_delay a = -1 is out of range"]),
    (dict(method="h-infinity"), ["method 'h-infinity' is unknown", "sls"]),
    (dict(input_weight=0.0), ["input_weight must be finite and > 0"]),
    (dict(state_weight=float("inf")), ["state_weight must be finite"]),
    (dict(state_weight=-1.0), ["state_weight must be finite and >= 0"]),
])
def test_bad_problems_raise_input_errors(kwargs, words):
    with pytest.raises(InputError) as info:
        SynthesisProblem(**kwargs)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("kwargs, words", [
    (dict(fir="yes"), ["fir must be true or false"]),
    (dict(horizon="20"), ["horizon T must be an integer"]),
    (dict(comm_speed="fast"), ["comm_speed c must be a number"]),
    (dict(state_weight="big"), ["state_weight must be a number or a matrix"]),
])
def test_problem_fields_of_the_wrong_type_raise_type_errors(kwargs, words):
    # a wrong type is a TypeError; a wrong value of the right type (above) an InputError
    with pytest.raises(TypeError) as info:
        SynthesisProblem(**kwargs)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("kwargs, words", [
    (dict(solver="gurobi"), ["solver 'gurobi' is unknown"]),
    (dict(n_jobs=0), ["n_jobs must be nonzero"]),
    (dict(n_jobs=-2), ["n_jobs = -2 is out of range"]),
    (dict(scheduler="localhost"), ["is not a Dask scheduler address"]),
])
def test_bad_run_settings_raise_input_errors(kwargs, words):
    with pytest.raises(InputError) as info:
        RunSettings(**kwargs)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("kwargs, words", [
    (dict(quiet="no"), ["quiet must be true or false"]),
    (dict(lqr_reference="auto"), ["lqr_reference must be true or false"]),
    (dict(n_jobs="3"), ["n_jobs must be an integer"]),
    (dict(scheduler=8786), ["scheduler must be a Dask address"]),
])
def test_run_settings_of_the_wrong_type_raise_type_errors(kwargs, words):
    with pytest.raises(TypeError) as info:
        RunSettings(**kwargs)
    for word in words:
        assert word in str(info.value)


def test_run_settings_are_not_part_of_the_problem(paper_problem):
    # how to solve (solver, processes, progress) is not what to solve: the maps are the same
    assert not {"solver", "n_jobs", "scheduler", "quiet"} & set(vars(paper_problem()))
    plain = synthesize(ring(), paper_problem())
    tuned = synthesize(ring(), paper_problem(), RunSettings(solver="columnwise", n_jobs=1, quiet=True))
    assert plain.problem == tuned.problem and plain.h2_cost == tuned.h2_cost
    with pytest.raises(TypeError, match="RunSettings"):
        synthesize(ring(), paper_problem(), settings={"solver": "cvxpy"})


@pytest.mark.parametrize("kwargs, words", [
    (dict(state_weight=np.eye(3)), ["state_weight has shape (3, 3)", "(8, 8)"]),
    (dict(input_weight=np.ones((4, 4))), ["input_weight must be positive definite"]),
    (dict(state_weight=np.triu(np.ones((8, 8)))), ["not symmetric"]),
    (dict(state_weight=np.full((8, 8), np.nan)), ["NaN or inf"]),
])
def test_weights_that_do_not_fit_the_plant_are_refused(kwargs, words):
    with pytest.raises(InputError) as info:
        synthesize(ring(), SynthesisProblem(locality=2, comm_speed=1, horizon=5, **kwargs))
    for word in words:
        assert word in str(info.value)


def test_synthesize_refuses_arguments_of_the_wrong_kind():
    # a wrong type is a TypeError (a wrong value of the right type is an InputError)
    with pytest.raises(TypeError, match="needs a Plant"):
        synthesize(np.eye(3), SynthesisProblem())
    with pytest.raises(TypeError, match="needs a SynthesisProblem"):
        synthesize(ring(), {"locality": 2})


def test_weight_matrices_shape_the_cost(check_maps, paper_problem):
    # doubling Q doubles the state part; a diagonal list is the same as its matrix
    plant = ring()
    diag = np.linspace(1.0, 2.0, 8)
    a = check_maps(synthesize(plant, paper_problem(state_weight=diag)))
    b = check_maps(synthesize(plant, paper_problem(state_weight=np.diag(diag))))
    assert a.h2_cost == pytest.approx(b.h2_cost, rel=1e-12)
    # the cost is the stacked H2 norm of the maps under the weights (DESIGN.md section 3)
    Q = np.diag(diag)
    total = sum(np.sum(r.toarray() * (Q @ r.toarray())) + 1e-6 * np.sum(m.toarray() ** 2) for r, m in zip(a.R, a.M))
    assert a.h2_cost == pytest.approx(total, rel=1e-12)


def test_large_plants_use_the_doubling_riccati_solver_and_agree_with_schur():
    import scipy.linalg as sla

    from mesocircuit.synthesis.lqr import SCHUR_LIMIT, lqr_gain

    plant = ring(SCHUR_LIMIT + 10)
    A, B = plant.dense_A(), plant.dense_B()
    Q, Ru = np.eye(A.shape[0]), 1e-6 * np.eye(B.shape[1])
    _, X = lqr_gain(A, B, Q, Ru)
    assert np.abs(X - sla.solve_discrete_are(A, B, Q, Ru)).max() <= 1e-9 * np.abs(X).max()
