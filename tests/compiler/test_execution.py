"""Running each compiled controller with its plant on an impulse at every node reproduces its maps."""

import numpy as np
import pytest

from mesocircuit.realizations.compile import compile_maps
from mesocircuit.graph import simulate_batch
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

from _tolerance import maps_tol


def impulse_responses(graph, steps):
    """x(k), u(k) for w(0) = e_j, every j: arrays (n, steps, n) and (n, steps, m)."""
    n = graph.n_states
    w = np.zeros((n, steps, n))
    w[np.arange(n), 0, np.arange(n)] = 1.0
    trace = simulate_batch(graph, w)
    return trace.x, trace.u


@pytest.mark.parametrize("method", ["mdesign", "lqr"])
def test_mdesign_and_lqr_graphs_reproduce_their_own_maps(method, request):
    maps = request.getfixturevalue(f"{method}_compiled").maps      # the paper's ring, T = 20 (conftest)
    # M-Design feeds w forward through an unstable plant: keep every gain (tol = 0) so that no
    # dropped gain is amplified by 1.8^k
    graph = compile_maps(maps, tol=0.0).graph
    T = maps.horizon
    x, u = impulse_responses(graph, T + 1)
    R, M = maps.dense_R(), maps.dense_M()
    tol = maps_tol(maps)
    for k in range(T + 1):
        assert np.abs(x[:, k, :].T - R[k]).max() <= tol
        assert np.abs(u[:, k, :].T - M[k]).max() <= tol
    if method == "lqr":
        A, B = maps.plant.dense_A(), maps.plant.dense_B()
        closed = A + B @ maps.K
        np.testing.assert_allclose(x[:, 5, :].T, np.linalg.matrix_power(closed, 4), rtol=0, atol=tol)


def test_fir_sls_graph_response_is_zero_after_the_horizon():
    maps = synthesize(ring(actuated="all"), SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=10,
                                                           fir=True, input_weight=1.0))
    graph = compile_maps(maps).graph
    x, u = impulse_responses(graph, 25)
    R, M = maps.dense_R(), maps.dense_M()
    tol = maps_tol(maps)
    for k in range(11):
        assert np.abs(x[:, k, :].T - R[k]).max() <= tol
        assert np.abs(u[:, k, :].T - M[k]).max() <= tol
    assert np.abs(x[:, 11:, :]).max() <= tol and np.abs(u[:, 11:, :]).max() <= tol
