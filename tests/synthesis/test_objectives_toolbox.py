"""The seed author's toolbox objectives beside H2, H-inf and L1: eps1 (the element-wise l1 norm, summed
over k) and one-to-one (the induced 1-to-1 norm, the largest column sum, maximized over k) of
S(k) = [Q^1/2 R(k); R_u^1/2 M(k)]. Checked by an independent cvxpy formulation of the SLS problem
(matrix variables, the recursion written out) and, on the paper's ring, by each design beating the
others on its own objective, evaluated here from the dense maps."""

import cvxpy as cp
import numpy as np
import pytest

import mesocircuit as mc
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

PAPER = dict(horizon=20, locality=2, comm_speed=1, act_delay=0, fir=False, input_weight=1e-6)


def _values(maps):
    R, M = maps.dense_R(), maps.dense_M()
    ru = float(maps.problem.input_weight)
    S = [np.vstack([R[k], np.sqrt(ru) * M[k]]) for k in range(1, maps.horizon + 1)]
    return {"eps1": float(sum(np.abs(s).sum() for s in S)),
            "one-to-one": float(max(np.abs(s).sum(axis=0).max() for s in S))}


def _independent_optimum(plant, objective, T):
    """Centralized FIR SLS with the objective, written from the SLS equations (Q = I, R_u = I)."""
    A, B = plant.dense_A(), plant.dense_B()
    n, m = B.shape
    R = [np.zeros((n, n))] + [cp.Variable((n, n)) for _ in range(T)]
    M = [np.zeros((m, n))] + [cp.Variable((m, n)) for _ in range(T)]
    cons = [R[1] == np.eye(n)] + [R[k + 1] == A @ R[k] + B @ M[k] for k in range(1, T)]
    cons += [A @ R[T] + B @ M[T] == 0]
    S = [cp.vstack([R[k], M[k]]) for k in range(1, T + 1)]
    value = sum(cp.sum(cp.abs(s)) for s in S) if objective == "eps1" else cp.max(cp.hstack([cp.norm(s, 1) for s in S]))
    prob = cp.Problem(cp.Minimize(value), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob.value


@pytest.mark.parametrize("objective", ["eps1", "one-to-one"])
def test_the_optimum_equals_an_independent_formulation(objective):
    A = 0.8 * (np.eye(4) + 0.4 * (np.eye(4, k=1) + np.eye(4, k=-1)))
    plant = mc.plant_from_matrices(A, np.eye(4)[:, [0, 1, 3]], actuator_node=[0, 1, 3], name="chain4", dt=1.0)
    ours = synthesize(plant, SynthesisProblem(method="sls", horizon=5, fir=True, input_weight=1.0, objective=objective))
    theirs = _independent_optimum(plant, objective, 5)
    assert _values(ours)[objective] == pytest.approx(theirs, rel=1e-6)
    assert f"objective {objective} = " in ours.notes[0]


def test_each_toolbox_design_is_optimal_for_its_own_objective():
    plant = ring()
    designs = {name: synthesize(plant, SynthesisProblem(**PAPER, objective=name))
               for name in ("h2", "eps1", "one-to-one")}
    value = {name: _values(maps) for name, maps in designs.items()}
    for objective in ("eps1", "one-to-one"):
        best = min(v[objective] for v in value.values())
        assert value[objective][objective] <= best * (1 + 1e-7)
    assert value["eps1"]["eps1"] < value["h2"]["eps1"] * (1 - 1e-3)
    assert designs["eps1"].normalized_cost is None and designs["h2"].normalized_cost is not None
    assert designs["eps1"].h2_cost > designs["h2"].h2_cost
