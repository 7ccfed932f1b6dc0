"""The backend reads any graph IR the executors accept (not only what the compiler emits), and refuses
the shapes it cannot turn into per-node code with one message naming the block."""

import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.analysis.memory import memory
from mesocircuit.ccode import CodegenError, build_programs, codegen
from mesocircuit.ccode.build import make, run_disturbance
from mesocircuit.core.errors import InputError
from mesocircuit.graph import BlockKind, GraphBuilder, PlantInfo, simulate

META = dict(n_states=2, n_inputs=1, n_nodes=2, state_node=np.array([0, 1]), actuator_node=np.array([1]),
            A=sp.csr_array(np.array([[0.9, 0.1], [0.2, 0.8]])), B=sp.csr_array(np.array([[0.0], [1.0]])))



def _hand_graph(cross_without_link=False, relay=False, meta=META, extra=None):
    """node 0 sends 0.5 x0 over a link of latency 2; node 1 delays it twice more and drives its
    actuator with u = -0.3 x1 + 0.7 (link) + 0.2 (link, 2 steps later)."""
    b = GraphBuilder(PlantInfo(**meta))
    plant = b.add_block(BlockKind.PLANT, -1)
    s0 = b.add_block(BlockKind.SENSOR, 0, index=0, source=0)
    s1 = b.add_block(BlockKind.SENSOR, 1, index=1, source=1)
    b.connect(plant, s0, src_port=0)
    b.connect(plant, s1, src_port=1)
    half = b.add_block(BlockKind.GAIN, 0, value=0.5)
    b.connect(s0, half)
    link = b.add_block(BlockKind.LINK, 1, value=2.0, source=0)
    b.connect(half, link)
    d1 = b.add_block(BlockKind.DELAY, 1, source=0, lag=3)
    d2 = b.add_block(BlockKind.DELAY, 1, source=0, lag=4)
    b.connect(link, d1)
    b.connect(d1, d2)
    g1, g2, g3 = (b.add_block(BlockKind.GAIN, 1, value=v) for v in (-0.3, 0.7, 0.2))
    if extra is not None:              # x1 -> the extra kind -> g1
        mid = b.add_block(extra, 1)
        b.connect(s1, mid)
        b.connect(mid, g1)
    else:
        b.connect(s0 if cross_without_link else s1, g1)
    b.connect(link, g2)
    b.connect(d2, g3)
    u = b.add_block(BlockKind.SUMMER, 1, index=0)
    for g in (g1, g2, g3):
        b.connect(g, u)
    act = b.add_block(BlockKind.ACTUATOR, 1, index=0)
    b.connect(u, act)
    b.connect(act, plant, dst_port=0)
    if relay:                       # node 1 forwards what it received from node 0 back to node 0
        back = b.add_block(BlockKind.LINK, 0, value=0.0, source=0)
        b.connect(link, back)
        sink = b.add_block(BlockKind.SUMMER, 0)
        b.connect(back, sink)
    return b.build()


@pytest.mark.parametrize("variant", ["per-node", "table"])
def test_a_hand_built_graph_runs_like_the_executor(cc, tmp_path, variant):
    graph = _hand_graph()
    code = codegen(graph, tmp_path / variant, variant=variant)
    assert code.resources.delay_cells.tolist() == [0, 2]
    assert code.resources.link_buffer_cells.tolist() == [0, 2]
    assert code.resources.multiply_adds.tolist() == [1, 3]       # the 0.5 is applied by the sender
    make(tmp_path / variant)
    w = np.random.default_rng(1).standard_normal((40, 2))
    got = run_disturbance(tmp_path / variant, w)
    tr = simulate(graph, w)
    want = np.concatenate([tr.x, tr.x_final[None]])
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()


def test_a_signal_crossing_nodes_without_a_link_is_refused():
    with pytest.raises(CodegenError, match=r"at node 1 reads a signal of node 0 without a link"):
        build_programs(_hand_graph(cross_without_link=True))


def test_a_relayed_message_is_refused():
    with pytest.raises(CodegenError, match="forwards a message that node 1 itself received"):
        build_programs(_hand_graph(relay=True))


def test_a_graph_without_plant_matrices_is_refused():
    graph = _hand_graph(meta={k: v for k, v in META.items() if k not in ("A", "B")})
    with pytest.raises(InputError, match="carries no A, B; the C harness simulates the plant"):
        build_programs(graph)


@pytest.fixture
def negate_kind():
    from mesocircuit.graph.kinds import BlockSpec, register_kind, unregister_kind

    code = register_kind(BlockSpec("NEGATE", "one", "scale", lambda g, b: f"n{int(g.node[b])}.negate",
                                   coefficient=lambda v: -np.ones(v.shape)))
    yield code
    unregister_kind(code)


def test_a_registered_kind_is_folded_by_its_declared_coefficient(cc, tmp_path, negate_kind):
    """A kind added to the block-kind table (out = -in, same step) needs no change to the backend."""
    graph = _hand_graph(extra=negate_kind)
    code = codegen(graph, tmp_path / "neg", variant="per-node")
    assert "0.3 * x_local[0]" in (tmp_path / "neg" / "node_1.c").read_text()    # -0.3 * -x1, folded
    make(tmp_path / "neg")
    w = np.random.default_rng(2).standard_normal((30, 2))
    got = run_disturbance(tmp_path / "neg", w)
    tr = simulate(graph, w)
    want = np.concatenate([tr.x, tr.x_final[None]])
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
    assert code.resources.multiply_adds.tolist() == [1, 3]     # the -1 is a subtraction, not a multiply


def test_a_sensing_delay_runs_as_a_link_inside_the_node(cc, tmp_path):
    """With sensing delay s = 1 each state reaches its own node's δ̂ summer through a latency-1
    element inside the node; the harness delivers it like any link, and the loop is the executor's."""
    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

    maps = synthesize(ring(), SynthesisProblem(method="sls", locality=4, comm_speed=1, horizon=20, sense_delay=1))
    compiled = compile_maps(maps)
    code = codegen(compiled, tmp_path / "s1", variant="per-node")
    assert code.resources.link_buffer_cells.sum() == memory(compiled.graph).link_elements
    make(tmp_path / "s1")
    w = np.random.default_rng(4).standard_normal((200, 8))
    got = run_disturbance(tmp_path / "s1", w)
    tr = simulate(compiled.graph, w)
    want = np.concatenate([tr.x, tr.x_final[None]])
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()


@pytest.mark.parametrize("method, realization, s", [("mdesign", None, 1), ("sls", "plant-model", 2)])
def test_a_link_reading_a_sensing_delay_is_generated_from_the_sensor(cc, tmp_path, method, realization, s):
    """M-Design sends w_j(t - s) and the plant model x_j(t - 1 - s) to neighbours straight out of the sensing
    delay: the generated link starts at the sensor with latency lambda + s (the sending node forms the
    signal itself), its buffer holds those s steps too, and the closed loop is the executor's."""
    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

    maps = synthesize(ring(), SynthesisProblem(method=method, locality=None, comm_speed=1, horizon=20, sense_delay=s))
    compiled = compile_maps(maps, realization=realization)
    graph = compiled.graph
    sense = graph.kind == BlockKind.SENSE
    reads_sense = np.flatnonzero((graph.kind[graph.dst] == BlockKind.LINK) & sense[graph.src])
    assert reads_sense.size   # the case at hand: links fed by a sensing delay
    prog = build_programs(graph)
    composed = prog.in_composed[np.isin(prog.in_link, graph.dst[reads_sense])]
    assert np.all(composed == s)
    out = tmp_path / "c"
    code = codegen(compiled, out, variant="per-node")
    mem = memory(graph)
    assert code.resources.link_buffer_cells.sum() == mem.link_elements + s * reads_sense.size
    make(out)
    steps = 24   # both loops keep the plant's unstable modes (spectral radius 1.8): a short run
    w = np.random.default_rng(5).standard_normal((steps, 8))
    got = run_disturbance(out, w)
    tr = simulate(graph, w)
    want = np.concatenate([tr.x, tr.x_final[None]])
    # round-off grows with the modes (1.8^steps eps, about 3e-10); a signal one step early or late is O(1)
    assert np.abs(got - want).max() <= 1e3 * 1.8 ** steps * np.finfo(float).eps * np.abs(want).max()
