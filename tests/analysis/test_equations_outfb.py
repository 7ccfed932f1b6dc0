"""The difference equations of the output-feedback realization (DESIGN.md section 9), read off the compiled
graph: run as a program with the plant, they drive the plant exactly as the graph's executor does, and
every coefficient is one of the maps' entries with the sign of the realization."""

import numpy as np
import pytest
import scipy.sparse as sp
import sympy

from mesocircuit.analysis import controller_equations
from mesocircuit.analysis.outfb import run_outfb
from mesocircuit.examples import example_path
from mesocircuit.pipeline import run
from mesocircuit.spec import load_spec


def _ring(sensed, d, s, T=6):
    spec = load_spec(example_path("paper_ring")).with_overrides(quiet=True, locality=d, horizon=T, sense_delay=s)
    return run(spec.with_overrides(feedback="output", sensed=sensed, measurement_noise=0.1))


@pytest.fixture(scope="module")
def even_ring():
    """The paper's ring sensed at the even nodes (d = 3, where it is feasible), a short horizon."""
    return _ring("even", 3, 0)


@pytest.fixture(scope="module", params=["even, s = 0", "all, s = 1"])
def ring_case(request, even_ring):
    """Besides the even ring, every node sensed with a sensing delay s = 1 (d = 4: d = 2, 3 are infeasible)."""
    return even_ring if request.param.endswith("0") else _ring("all", 4, 1, T=4)


def _program(graph):
    """Every node's equations as (lhs name, [(coefficient, signal name, lag)]) in the order they are printed."""
    t = sympy.Symbol("t")
    program = []
    for node in range(graph.n_nodes):
        for eq in controller_equations(graph, node).equations:
            terms = []
            for term in sympy.Add.make_args(eq.rhs):
                coef, call = term.as_coeff_Mul()
                terms.append((float(coef), call.func.__name__, int(t - call.args[0])))
            program.append((eq.lhs.func.__name__, terms))
    return program


def test_equations_executed_with_the_plant_give_the_executors_u(ring_case):
    graph, maps = ring_case.compiled.graph, ring_case.maps
    n, m, p = graph.n_states, graph.n_inputs, maps.measurement.n_sensors
    A, B = graph.plant.A.toarray(), graph.plant.B.toarray()
    steps = 3 * maps.horizon
    rng = np.random.default_rng(7)
    w, v = rng.standard_normal((steps, n)), 0.1 * rng.standard_normal((steps, p))
    want = np.array([u[:, 0] for _, _, u in run_outfb(graph, lambda t: w[t][:, None], lambda t: v[t][:, None],
                                                      steps, 1)])
    program = _program(graph)
    kinds = {name.split("_")[0] for name, _ in program}
    assert kinds == {"y", "beta", "u"}                    # the three summers of section 9, nothing else
    # order: y, beta, u per node; beta reads only the past and u reads beta(t), y(t): evaluate y, beta, u
    rank = {"y": 0, "beta": 1, "u": 2}
    program.sort(key=lambda line: rank[line[0].split("_")[0]])
    history = {}
    x = np.zeros(n)
    got = np.zeros((steps, m))

    def value(name, t):
        if t < 0:
            return 0.0
        kind, i = name.split("_")
        if kind == "x":
            return x[int(i)] if t == now else None
        if kind == "v":
            return v[t, int(i)]
        return history[name, t]

    for now in range(steps):
        for name, terms in program:
            history[name, now] = sum(c * value(s, now - lag) for c, s, lag in terms)
        u = np.array([history[f"u_{a}", now] for a in range(m)])
        got[now] = u
        x = A @ x + B @ u + w[now]
    scale = np.abs(want).max()
    assert scale > 0.1
    assert np.abs(got - want).max() <= 1e-9 * scale


def test_coefficients_are_the_maps_entries_with_the_realizations_signs(even_ring):
    graph, maps = even_ring.compiled.graph, even_ring.maps
    T = maps.horizon
    dropped = even_ring.compiled.tol * even_ring.compiled.max_gain   # gains at or below this were not kept
    node = 2                                      # holds state 2, sensor 1 and actuator 1
    eqs = {eq.lhs.func.__name__: eq.rhs for eq in controller_equations(graph, node).equations}
    assert sorted(eqs) == ["beta_2", "u_1", "y_1"]
    t = sympy.Symbol("t")

    def coef(rhs, name, lag):
        return float(rhs.coeff(sympy.Function(name)(t - lag)))

    Cd = sp.csr_array(maps.measurement.C).toarray()
    assert coef(eqs["y_1"], "x_2", 0) == Cd[1, 2] and coef(eqs["y_1"], "v_1", 0) == 1.0
    for k in range(2, T + 1):
        for j in (1, 3):                          # beta(t) = -R(k) beta(t+1-k): lag k-1
            assert coef(eqs["beta_2"], f"beta_{j}", k - 1) == pytest.approx(-maps.R[k].toarray()[2, j], abs=dropped)
    for k in range(1, T + 1):
        for q in (0, 1, 2):                       # -N(k) y(t-k)
            assert coef(eqs["beta_2"], f"y_{q}", k) == pytest.approx(-maps.N[k].toarray()[2, q], abs=dropped)
        assert coef(eqs["u_1"], "beta_2", k - 1) == pytest.approx(maps.M[k].toarray()[1, 2], abs=dropped)
    for k in range(0, T + 1):
        assert coef(eqs["u_1"], "y_1", k) == pytest.approx(maps.L[k].toarray()[1, 1], abs=dropped)
    text = controller_equations(graph, node).text
    assert "output feedback" in text.splitlines()[0] and "y_1(t) = x_2(t) + v_1(t)" in text
