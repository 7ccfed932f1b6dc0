"""Executing signal-flow graphs with their plant: both executors follow the ir.py semantics, agree
with each other, and reject malformed input with one clear error."""

import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.core.errors import GraphError, InputError
from mesocircuit.graph.execute import lower, simulate, simulate_batch
from mesocircuit.graph.ir import BlockKind, GraphBuilder, PlantInfo, Role

from _tolerance import close, maps_tol

EXECUTORS = ("reference", "vectorized")


def _builder(A, B) -> GraphBuilder:
    A, B = sp.csr_array(np.atleast_2d(A)), sp.csr_array(np.atleast_2d(B))
    n, m = B.shape
    return GraphBuilder(PlantInfo(n_states=n, n_inputs=m, n_nodes=n, A=A, B=B))


def _static_gain_graph(a, k):
    """Scalar plant x(t+1) = a x + u + w with u = -k x."""
    b = _builder([[a]], [[1.0]])
    plant = b.add_block(BlockKind.PLANT, -1)
    sensor = b.add_block(BlockKind.SENSOR, 0, index=0)
    gain = b.add_block(BlockKind.GAIN, 0, role=Role.K_GAIN, value=-k, index=0, source=0)
    act = b.add_block(BlockKind.ACTUATOR, 0, index=0)
    b.connect(plant, sensor, src_port=0)
    b.connect(sensor, gain)
    b.connect(gain, act)
    b.connect(act, plant, dst_port=0)
    return b.build()


def _disturbance_to_input(n_states, path):
    """A plant with A = 0, B = 0 (so u is only observed): u_0 = path(w_0) for a chain of blocks."""
    b = _builder(np.zeros((n_states, n_states)), np.zeros((n_states, 1)))
    plant = b.add_block(BlockKind.PLANT, -1)
    prev = b.add_block(BlockKind.DIST_SENSOR, 0, index=0)
    b.connect(plant, prev, src_port=n_states + 0)
    for kind, node, attrs in path:
        blk = b.add_block(kind, node, **attrs)
        b.connect(prev, blk)
        prev = blk
    act = b.add_block(BlockKind.ACTUATOR, 0, index=0)
    b.connect(prev, act)
    b.connect(act, plant, dst_port=0)
    return b.build()


def _random_sls_like_graph(seed=3, n=5):
    """Several nodes on a ring, each with a delta-hat summer, a delay line, an x-hat summer of R gains
    (own delay line and neighbours' links of latency 0..2 followed by delay cells), u summers of M
    gains (reading lag-0 links too), a static K gain and a disturbance sensor path."""
    rng = np.random.default_rng(seed)
    adj = np.roll(np.eye(n), 1, axis=1) + np.roll(np.eye(n), -1, axis=1)
    A = 0.3 * (np.eye(n) + adj)
    act_nodes = np.array([0, 2, 3])
    B = np.zeros((n, act_nodes.size))
    B[act_nodes, np.arange(act_nodes.size)] = 1.0
    b = _builder(A, B)
    plant = b.add_block(BlockKind.PLANT, -1)

    def gain():
        return float(rng.uniform(-0.2, 0.2))

    sensors = [b.add_block(BlockKind.SENSOR, i, index=i) for i in range(n)]
    for i in range(n):
        b.connect(plant, sensors[i], src_port=i)
    no_delta = n - 1                      # the last node runs without a delta-hat summer
    delta = {i: b.add_block(BlockKind.SUMMER, i, role=Role.DELTA, index=i) for i in range(n) if i != no_delta}
    xhat = {i: b.add_block(BlockKind.SUMMER, i, role=Role.XHAT, index=i) for i in delta}
    for i in delta:
        b.connect(sensors[i], delta[i], sign=1)
        b.connect(xhat[i], delta[i], sign=-1)
    u_sum = {p: b.add_block(BlockKind.SUMMER, int(act_nodes[p]), role=Role.U, index=p)
             for p in range(act_nodes.size)}
    for p in u_sum:
        act = b.add_block(BlockKind.ACTUATOR, int(act_nodes[p]), index=p)
        b.connect(u_sum[p], act)
        b.connect(act, plant, dst_port=p)

    def line(node, signal, source, cells):
        out, prev = [], signal
        for lag in range(1, cells + 1):
            d = b.add_block(BlockKind.DELAY, node, role=Role.LINE, source=source, lag=lag)
            b.connect(prev, d)
            out.append(d)
            prev = d
        return out

    for i in delta:
        taps = line(i, delta[i], i, 3)
        for j in (i - 1, i + 1):
            j %= n
            if j in delta:
                link = b.add_block(BlockKind.LINK, i, role=Role.LINK, value=int(rng.integers(0, 3)),
                                   source=j)
                b.connect(delta[j], link)
                taps += line(i, link, j, 2)
                if i in act_nodes:
                    m0 = b.add_block(BlockKind.GAIN, i, role=Role.M_GAIN, value=gain(), source=j)
                    b.connect(link, m0)
                    b.connect(m0, u_sum[int(np.flatnonzero(act_nodes == i)[0])])
        for tap in taps:
            r = b.add_block(BlockKind.GAIN, i, role=Role.R_GAIN, value=gain(), index=i, source=i)
            b.connect(tap, r)
            b.connect(r, xhat[i])
            if i in act_nodes:
                mg = b.add_block(BlockKind.GAIN, i, role=Role.M_GAIN, value=gain())
                b.connect(tap, mg)
                b.connect(mg, u_sum[int(np.flatnonzero(act_nodes == i)[0])], sign=int(rng.choice([-1, 1])))
    kx = b.add_block(BlockKind.GAIN, no_delta, role=Role.K_GAIN, value=-0.1)
    b.connect(sensors[no_delta], kx)
    b.connect(kx, u_sum[2])
    ws = b.add_block(BlockKind.DIST_SENSOR, 1, index=1)
    b.connect(plant, ws, src_port=n + 1)
    wd = line(1, ws, 1, 1)[0]
    wg = b.add_block(BlockKind.GAIN, 1, role=Role.M_GAIN, value=0.05)
    b.connect(wd, wg)
    b.connect(wg, u_sum[0])
    return b.build(), no_delta


def _assert_traces_agree(a, b):
    for name in ("x", "x_final", "u", "dhat", "xhat"):
        left, right = getattr(a, name), getattr(b, name)
        assert left.shape == right.shape, name
        np.testing.assert_array_equal(np.isnan(left), np.isnan(right))
        np.testing.assert_allclose(left, right, rtol=0, atol=close(left), equal_nan=True, err_msg=name)


# ------------------------------------------------------------------ semantics, one fact each

@pytest.mark.parametrize("executor", EXECUTORS)
def test_static_gain_reproduces_closed_form_response(executor):
    a, k, steps = 1.5, 0.9, 30
    rng = np.random.default_rng(0)
    w = rng.standard_normal((steps, 1))
    tr = simulate(_static_gain_graph(a, k), w, executor=executor)
    # x(t) = sum_{s < t} (a - k)^(t - 1 - s) w(s)
    expected = np.zeros(steps + 1)
    for t in range(1, steps + 1):
        expected[t] = (a - k) * expected[t - 1] + w[t - 1, 0]
    tol = close(expected)
    np.testing.assert_allclose(tr.x[:, 0], expected[:steps], rtol=0, atol=tol)
    np.testing.assert_allclose(tr.x_final, expected[steps:], rtol=0, atol=tol)
    np.testing.assert_allclose(tr.u[:, 0], -k * expected[:steps], rtol=0, atol=tol)


@pytest.mark.parametrize("executor", EXECUTORS)
def test_plant_starts_at_rest_and_impulse_enters_next_step(executor):
    w = np.zeros((4, 1))
    w[0, 0] = 1.0
    tr = simulate(_static_gain_graph(0.5, 0.0), w, executor=executor)
    np.testing.assert_allclose(tr.x[:, 0], [0.0, 1.0, 0.5, 0.25])


@pytest.mark.parametrize("executor", EXECUTORS)
def test_unit_delay_line_delays_by_its_length(executor):
    graph = _disturbance_to_input(1, [(BlockKind.DELAY, 0, {})] * 3)
    w = np.random.default_rng(1).standard_normal((12, 1))
    tr = simulate(graph, w, executor=executor)
    np.testing.assert_array_equal(tr.u[:3, 0], 0.0)
    np.testing.assert_array_equal(tr.u[3:, 0], w[:-3, 0])


@pytest.mark.parametrize("executor", EXECUTORS)
@pytest.mark.parametrize("latency", [0, 1, 2, 5])
def test_link_delays_its_signal_by_exactly_its_latency(executor, latency):
    graph = _disturbance_to_input(2, [(BlockKind.LINK, 1, dict(value=latency, source=0))])
    w = np.random.default_rng(2).standard_normal((10, 2))
    tr = simulate(graph, w, executor=executor)
    np.testing.assert_array_equal(tr.u[:latency, 0], 0.0)
    np.testing.assert_array_equal(tr.u[latency:, 0], w[:10 - latency, 0])


def test_lowered_state_holds_one_cell_per_step_of_latency():
    graph = _disturbance_to_input(1, [(BlockKind.LINK, 0, dict(value=3)), (BlockKind.DELAY, 0, {}),
                                      (BlockKind.LINK, 0, dict(value=0))])
    low = lower(graph)
    assert low.n_cells == 4
    assert low.Phi.shape == (1 + 4, 1 + 4)
    assert sorted(low.cell_lag.tolist()) == [1, 1, 2, 3]


@pytest.mark.parametrize("executor", EXECUTORS)
def test_summer_applies_edge_signs(executor):
    b = _builder(np.zeros((2, 2)), np.zeros((2, 1)))
    plant = b.add_block(BlockKind.PLANT, -1)
    w0 = b.add_block(BlockKind.DIST_SENSOR, 0, index=0)
    w1 = b.add_block(BlockKind.DIST_SENSOR, 1, index=1)
    twice = b.add_block(BlockKind.GAIN, 0, value=2.0)
    total = b.add_block(BlockKind.SUMMER, 0, role=Role.U, index=0)
    act = b.add_block(BlockKind.ACTUATOR, 0, index=0)
    b.connect(plant, w0, src_port=2)
    b.connect(plant, w1, src_port=3)
    b.connect(w1, twice)
    b.connect(w0, total, sign=1)
    b.connect(twice, total, sign=-1)
    b.connect(w0, total, sign=-1)   # the same signal twice with opposite signs cancels
    b.connect(w1, total, sign=1)
    b.connect(total, act)
    b.connect(act, plant, dst_port=0)
    w = np.random.default_rng(4).standard_normal((8, 2))
    tr = simulate(b.build(), w, executor=executor)
    np.testing.assert_allclose(tr.u[:, 0], -w[:, 1], rtol=0, atol=close(w))


@pytest.mark.parametrize("executor", EXECUTORS)
def test_delta_hat_is_state_minus_prediction_and_absent_summers_are_marked(executor):
    graph, no_delta = _random_sls_like_graph()
    w = np.random.default_rng(5).standard_normal((50, graph.n_states))
    tr = simulate(graph, w, executor=executor)
    assert tr.x.shape == tr.dhat.shape == tr.xhat.shape == (50, graph.n_states)
    assert tr.u.shape == (50, graph.n_inputs)
    has = np.arange(graph.n_states) != no_delta
    np.testing.assert_allclose(tr.dhat[:, has], tr.x[:, has] - tr.xhat[:, has], rtol=0, atol=close(tr.x, tr.xhat))
    assert np.all(np.isnan(tr.dhat[:, no_delta]))
    assert np.all(tr.xhat[:, no_delta] == 0.0)
    assert np.any(tr.xhat[1:, has] != 0.0)


# ------------------------------------------------------------------ the two executors agree

@pytest.mark.parametrize("seed", [3, 11])
def test_executors_agree_on_random_graph_over_200_steps(seed):
    graph, _ = _random_sls_like_graph(seed=seed, n=6)
    w = np.random.default_rng(seed).standard_normal((200, graph.n_states))
    ref = simulate(graph, w, executor="reference")
    vec = simulate(graph, w, executor="vectorized")
    assert np.max(np.abs(ref.x)) > 0.1          # the loop is exercised, not trivially zero
    _assert_traces_agree(ref, vec)


def test_batch_run_equals_separate_runs_and_a_lowered_graph_can_be_reused():
    graph, _ = _random_sls_like_graph(seed=7)
    W = np.random.default_rng(7).standard_normal((3, 40, graph.n_states))
    batch = simulate_batch(graph, W)
    assert batch.x.shape == (3, 40, graph.n_states) and batch.x_final.shape == (3, graph.n_states)
    low = lower(graph)
    for i in range(3):
        one = simulate(low, W[i])
        for name in ("x", "x_final", "u", "dhat", "xhat"):
            want = getattr(one, name)
            np.testing.assert_allclose(getattr(batch, name)[i], want, rtol=0, atol=close(want),
                                       equal_nan=True, err_msg=name)


def test_expanded_one_step_map_is_the_closed_loop_transition():
    a, k = 1.5, 0.9
    low = lower(_static_gain_graph(a, k))
    np.testing.assert_allclose(low.Phi.toarray(), [[a - k]])
    np.testing.assert_allclose(low.Gamma.toarray(), [[1.0]])
    np.testing.assert_allclose(low.C.toarray(), [[-k], [0.0], [0.0]])     # rows u, dhat, xhat


def test_expanded_maps_reproduce_the_staged_run():
    graph, no_delta = _random_sls_like_graph(seed=5)
    low = lower(graph)
    w = np.random.default_rng(5).standard_normal((60, graph.n_states))
    tr = simulate(low, w)
    Phi, Gamma, C, D = low.Phi, low.Gamma, low.C, low.D
    z = np.zeros(low.n_z)
    m, n = graph.n_inputs, graph.n_states
    tol = close(tr.x, tr.u, tr.xhat)
    for t in range(60):
        y = C @ z + D @ w[t]
        np.testing.assert_allclose(z[:n], tr.x[t], rtol=0, atol=tol)
        np.testing.assert_allclose(y[:m], tr.u[t], rtol=0, atol=tol)
        np.testing.assert_allclose(y[m + n:], tr.xhat[t], rtol=0, atol=tol)
        z = Phi @ z + Gamma @ w[t]


def test_compiled_paper_ring_executors_agree_and_an_impulse_reproduces_R_and_M(paper_compiled):
    compiled = paper_compiled
    maps, graph = compiled.maps, compiled.graph
    w = np.random.default_rng(0).standard_normal((200, graph.n_states))
    _assert_traces_agree(simulate(graph, w, executor="reference"), simulate(graph, w))
    # w(0) = e_j: x(k) = R(k) e_j and u(k) = M(k) e_j up to the horizon (DESIGN.md section 6), to
    # within what the compiler's gain tolerance cost
    n, T = graph.n_states, maps.horizon
    impulses = np.zeros((n, T + 1, n))
    impulses[np.arange(n), 0, np.arange(n)] = 1.0
    tr = simulate_batch(graph, impulses)
    tol = maps_tol(maps) + compiled.realization_error
    for k in range(1, T + 1):
        np.testing.assert_allclose(tr.x[:, k, :].T, maps.R[k].toarray(), atol=tol, err_msg=f"R({k})")
        np.testing.assert_allclose(tr.u[:, k, :].T, maps.M[k].toarray(), atol=tol, err_msg=f"M({k})")


# ------------------------------------------------------------------ algebraic loops

def _loop_graph(with_delay: bool):
    b = _builder([[0.5]], [[1.0]])
    plant = b.add_block(BlockKind.PLANT, -1)
    sensor = b.add_block(BlockKind.SENSOR, 0, index=0)
    total = b.add_block(BlockKind.SUMMER, 0, role=Role.U, index=0)
    feedback = b.add_block(BlockKind.GAIN, 0, value=0.5)
    act = b.add_block(BlockKind.ACTUATOR, 0, index=0)
    b.connect(plant, sensor, src_port=0)
    b.connect(sensor, total)
    b.connect(total, feedback)
    if with_delay:
        d = b.add_block(BlockKind.DELAY, 0)
        b.connect(feedback, d)
        b.connect(d, total)
    else:
        b.connect(feedback, total)
    b.connect(total, act)
    b.connect(act, plant, dst_port=0)
    return b.build(), dict(total=total, feedback=feedback)


@pytest.mark.parametrize("run", [lambda g, w: simulate(g, w, executor="reference"),
                                 lambda g, w: simulate(g, w), lambda g, w: lower(g)])
def test_algebraic_loop_is_refused_naming_its_blocks(run):
    graph, ids = _loop_graph(with_delay=False)
    with pytest.raises(GraphError, match="algebraic loop") as info:
        run(graph, np.zeros((5, 1)))
    msg = str(info.value)
    assert graph.block_name(ids["total"]) in msg and graph.block_name(ids["feedback"]) in msg
    assert "delay" in msg                      # says how to break it
    assert set(info.value.cycle) == {ids["total"], ids["feedback"]}


@pytest.mark.parametrize("executor", EXECUTORS)
def test_a_unit_delay_breaks_the_loop(executor):
    graph, _ = _loop_graph(with_delay=True)
    w = np.zeros((6, 1))
    w[0] = 1.0
    tr = simulate(graph, w, executor=executor)
    # u(t) = x(t) + 0.5 u(t-1); x(t+1) = 0.5 x + u + w
    x, u_prev, xs = 0.0, 0.0, []
    for t in range(6):
        u = x + 0.5 * u_prev
        xs.append(x)
        x, u_prev = 0.5 * x + u + w[t, 0], u
    np.testing.assert_allclose(tr.x[:, 0], xs)


# ------------------------------------------------------------------ bad input

@pytest.mark.parametrize("executor", EXECUTORS)
@pytest.mark.parametrize("w, steps, needle", [
    (np.zeros((5, 2)), None, r"\(steps, 1\).*got \(5, 2\)"),
    (np.zeros(5), None, r"got \(5,\)"),
    (np.zeros((5, 1)), 4, r"\(4, 1\).*got \(5, 1\)"),
    (np.zeros((0, 1)), None, "steps must be >= 1"),
    (np.zeros((5, 1)), 0, "steps must be >= 1"),
    (np.array([[0.0], [np.nan]]), None, "NaN or inf"),
    (np.array([[np.inf]]), None, "NaN or inf"),
    ([["a"]], None, "numeric"),
])
def test_bad_disturbance_is_refused_with_expected_and_actual_shape(executor, w, steps, needle):
    with pytest.raises(InputError, match=needle):
        simulate(_static_gain_graph(0.5, 0.1), w, steps=steps, executor=executor)


def test_transposed_disturbance_gets_a_hint():
    b = _builder(np.zeros((3, 3)), np.zeros((3, 1)))
    b.add_block(BlockKind.PLANT, -1)
    with pytest.raises(InputError, match="transposed"):
        simulate(b.build(), np.zeros((3, 10)))


def test_graph_without_plant_is_refused():
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=1, n_nodes=1))
    b.add_block(BlockKind.SUMMER, 0)
    with pytest.raises(InputError, match="no plant block"):
        simulate(b.build(), np.zeros((3, 1)))


def test_unknown_executor_is_refused():
    with pytest.raises(InputError, match="executor"):
        simulate(_static_gain_graph(0.5, 0.1), np.zeros((3, 1)), executor="fast")
