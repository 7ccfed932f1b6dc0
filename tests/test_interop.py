"""python-control interop: a discrete-time StateSpace becomes a Plant; the compiled controller
becomes a StateSpace x -> u that, closed with the plant in python-control, reproduces R(k) e_j and
M(k) e_j on an impulse."""

import control
import networkx as nx
import numpy as np
import pytest

from mesocircuit import from_statespace, to_statespace
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize
from mesocircuit.synthesis.swing import swing_plant

from _tolerance import close, maps_tol

N_BUSES = 6


def _swing_statespace(dt):
    rng = np.random.default_rng(3)
    plant = swing_plant(nx.cycle_graph(N_BUSES), inertia=rng.uniform(2, 6, N_BUSES),
                        damping=rng.uniform(0.5, 1.5, N_BUSES), dt=0.2)
    A, B = plant.dense_A(), plant.dense_B()
    return plant, control.ss(A, B, np.eye(A.shape[0]), np.zeros(B.shape), dt)


def _closed_loop(A, B, K):
    """Plant with inputs (u, w) and outputs x, closed with K: w -> (x, u)."""
    n, m = B.shape
    P = control.ss(A, np.hstack([B, np.eye(n)]), np.eye(n), np.zeros((n, m + n)), True,
                   inputs=[f"u[{p}]" for p in range(m)] + [f"w[{i}]" for i in range(n)],
                   outputs=[f"x[{i}]" for i in range(n)], name="plant")
    return control.interconnect([P, K], inputs=[f"w[{i}]" for i in range(n)],
                                outputs=[f"x[{i}]" for i in range(n)] + [f"u[{p}]" for p in range(m)])


def test_from_statespace_takes_multistate_maps_and_default_topology():
    plant, sys = _swing_statespace(True)
    got = from_statespace(sys, state_node=plant.state_node)
    assert got.actuator_node.tolist() == plant.actuator_node.tolist()  # B drives each bus's own states
    assert sorted(map(sorted, got.topology.edges)) == sorted(map(sorted, plant.topology.edges))
    assert got.n_nodes == N_BUSES and got.n_states == 2 * N_BUSES


def test_continuous_time_statespace_is_refused_with_c2d_advice():
    sys = control.ss([[-1.0, 0.0], [0.0, -3.0]], np.eye(2), np.eye(2), np.zeros((2, 2)))
    with pytest.raises(InputError, match=r"continuous-time.*control\.c2d\(sys, dt\) with dt <= 0\.0333"):
        from_statespace(sys)


def test_to_statespace_closed_with_the_plant_reproduces_the_fir_maps():
    plant, sys = _swing_statespace(True)
    A, B = plant.dense_A(), plant.dense_B()
    maps = synthesize(from_statespace(sys, state_node=plant.state_node),
                      SynthesisProblem(locality=2, comm_speed=1, horizon=10, fir=True))
    K = to_statespace(compile_maps(maps, tol=0.0))
    assert K.nstates == plant.n_states * (maps.horizon - 1) and control.isdtime(K, strict=True)
    loop = _closed_loop(A, B, K)
    T, n = maps.horizon, plant.n_states
    steps = 3 * T
    R, M = maps.dense_R(), maps.dense_M()
    tol = maps_tol(maps)
    for j in (0, 5, n - 1):
        out = np.squeeze(control.impulse_response(loop, T=np.arange(steps), input=j).outputs)
        x, u = out[:n], out[n:]
        want_x = np.zeros((n, steps))
        want_u = np.zeros((plant.n_inputs, steps))
        want_x[:, :T + 1] = R[:, :, j].T
        want_u[:, :T + 1] = M[:, :, j].T
        assert np.abs(x - want_x).max() <= tol  # FIR: zero after T, in python-control's simulation too
        assert np.abs(u - want_u).max() <= tol


def test_lqr_controller_is_a_static_gain():
    maps = synthesize(ring(), SynthesisProblem(method="lqr"))
    K = to_statespace(compile_maps(maps, tol=0.0))
    assert K.nstates == 0
    np.testing.assert_allclose(K.D, maps.K, rtol=0, atol=close(maps.K))


def test_mdesign_has_no_state_feedback_realization():
    maps = synthesize(ring(), SynthesisProblem(method="mdesign", locality=2, comm_speed=1, horizon=6))
    with pytest.raises(InputError, match="disturbance"):
        to_statespace(compile_maps(maps))
