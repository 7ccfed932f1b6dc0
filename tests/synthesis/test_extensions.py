"""The extension API: an objective term or constraints as functions of the cvxpy expressions of R(k),
M(k), passed to synthesize. Each hook is checked against the same problem expressed without it."""

import cvxpy as cp
import numpy as np
import pytest

import mesocircuit as mc
from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import SynthesisProblem, synthesize


def _max_diff(a, b):
    return max(float(np.abs((x - y).toarray()).max(initial=0.0)) for x, y in zip(a, b))


def test_no_actuator_zero_ever_equals_the_plant_without_it(paper_spec):
    plant = paper_spec.plant
    problem = SynthesisProblem(method="sls", horizon=20, locality=3, comm_speed=1)
    hooked = synthesize(plant, problem, extra_constraints=lambda R, M: [M[k][0, :] == 0 for k in range(len(M))])
    A, B = plant.dense_A(), plant.dense_B()
    reduced = mc.plant_from_matrices(A, B[:, 1:], actuator_node=plant.actuator_node[1:], name="ring without u0",
                                     dt=1.0)
    plain = synthesize(reduced, problem)
    assert hooked.extensions == ("constraints",)
    assert max(float(np.abs(m.toarray()[0]).max(initial=0.0)) for m in hooked.M) <= 1e-9
    assert hooked.h2_cost == pytest.approx(plain.h2_cost, rel=1e-6)
    assert _max_diff(hooked.R, plain.R) <= 1e-5 * max(abs(r).max() for r in plain.R)


def test_extra_objective_on_M_equals_a_larger_input_weight(paper_spec):
    plant, mu = paper_spec.plant, 0.05
    problem = SynthesisProblem(method="sls", horizon=20, locality=2, comm_speed=1, input_weight=1e-6)
    hooked = synthesize(plant, problem, extra_objective=lambda R, M: mu * sum(cp.sum_squares(m) for m in M))
    plain = synthesize(plant, problem.replace(input_weight=1e-6 + mu))
    scale = max(abs(m).max() for m in plain.M)
    assert _max_diff(hooked.M, plain.M) <= 1e-5 * scale
    assert _max_diff(hooked.R, plain.R) <= 1e-5 * scale
    assert hooked.normalized_cost is None      # what was minimized is not the H2 of the problem alone


def test_hooks_refuse_what_they_cannot_use(paper_spec):
    plant = paper_spec.plant
    problem = SynthesisProblem(method="sls", horizon=10, locality=3, comm_speed=1)
    with pytest.raises(TypeError, match="extra_constraints"):
        synthesize(plant, problem, extra_constraints="M[0] == 0")
    with pytest.raises(InputError, match="not a cvxpy constraint"):
        synthesize(plant, problem, extra_constraints=lambda R, M: [True])
    with pytest.raises(InputError, match="not convex"):
        synthesize(plant, problem, extra_objective=lambda R, M: -cp.sum_squares(M[1]))
    with pytest.raises(InputError, match="LQR"):
        synthesize(plant, problem.replace(method="lqr"), extra_objective=lambda R, M: 0)
