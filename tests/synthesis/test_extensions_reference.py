"""The extension hooks against problems written without them: a limit on one link's gains equals the
same SLS problem written directly in cvxpy (from the paper's constraints, not from our solver). (The
actuator constraint and the objective term are checked in test_extensions.py.)"""

import cvxpy as cp
import numpy as np
import pytest

import mesocircuit as mc
from mesocircuit.synthesis import SynthesisProblem, synthesize

# the link 1 -> 2 of a 6-node ring (actuated at every node): the gains M(k)[2, 1], actuator 2 reading state 1
ACTUATOR, STATE, LIMIT = 2, 1, 0.05


def _reference(plant, T: int, input_weight: float, limit: float):
    """min sum_k ||R(k)||_F^2 + r ||M(k)||_F^2 over R(1) = I, R(k+1) = A R(k) + B M(k) (k < T),
    A R(T) + B M(T) = 0 (FIR), |M(k)[a, j]| <= limit: the centralized SLS problem, written here."""
    A, B = plant.dense_A(), plant.dense_B()
    n, m = B.shape
    R = [cp.Variable((n, n)) for _ in range(T)]
    M = [cp.Variable((m, n)) for _ in range(T)]
    cons = [R[0] == np.eye(n), A @ R[-1] + B @ M[-1] == 0]
    cons += [R[k + 1] == A @ R[k] + B @ M[k] for k in range(T - 1)]
    cons += [cp.abs(M[k][ACTUATOR, STATE]) <= limit for k in range(T)]
    cost = sum(cp.sum_squares(r) + input_weight * cp.sum_squares(x) for r, x in zip(R, M))
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == cp.OPTIMAL
    return prob.value, [x.value for x in M]


def test_a_limit_on_one_links_gain_equals_the_problem_written_without_the_hook():
    plant = mc.ring(6, spectral_radius=1.2, actuated="all")
    problem = SynthesisProblem(method="sls", horizon=8, locality=None, fir=True, input_weight=0.1)
    free = synthesize(plant, problem)
    assert max(abs(m[ACTUATOR, STATE]) for m in free.M) > 4 * LIMIT   # the limit binds: the test can fail

    def link_limit(R, M):
        return [cp.abs(M[k][ACTUATOR, STATE]) <= LIMIT for k in range(len(M))]

    hooked = synthesize(plant, problem, extra_constraints=link_limit)
    cost, M_ref = _reference(plant, 8, 0.1, LIMIT)
    assert hooked.h2_cost == pytest.approx(cost, rel=1e-7)
    assert hooked.h2_cost > free.h2_cost * (1 + 1e-4)
    gains = [float(m[ACTUATOR, STATE]) for m in hooked.M]
    assert max(abs(g) for g in gains) <= LIMIT * (1 + 1e-6)
    # the maps themselves, M(k) for k = 1..T (ours hold M(0) = 0 in front), to a tolerance relative to the cost
    worst = max(float(np.abs(hooked.M[k + 1].toarray() - M_ref[k]).max()) for k in range(8))
    assert worst <= 1e-5 * np.sqrt(cost)
