"""The block-kind table: a kind declared once (graph/kinds.py) is handled by validation, the
schedule, both executors, the structural trace and the DOT/JSON exporters, with no other change."""

import numpy as np
import pytest

from mesocircuit.analysis.structure import trace_chains
from mesocircuit.core.errors import GraphError
from mesocircuit.graph import GraphBuilder, PlantInfo, simulate
from mesocircuit.graph.export_dot import to_dot
from mesocircuit.graph.export_json import graph_from_json, graph_to_json
from mesocircuit.graph.ir import BlockKind
from mesocircuit.graph.kinds import BlockSpec, register_kind, spec_of, unregister_kind
from mesocircuit.graph.loops import delay_free_schedule

from _tolerance import close

EXECUTORS = ("reference", "vectorized")


@pytest.fixture
def kinds():
    """Two test-only kinds: NEGATE (out = -in, same step) and ECHO (out(t) = value * in(t - 2))."""
    negate = register_kind(BlockSpec(
        "NEGATE", "one", "scale", lambda g, b: f"n{int(g.node[b])}.negate", coefficient=lambda v: -np.ones(v.shape),
        dot_label=lambda g, b, feeder: "−1 (test)", dot_shape=dict(shape="triangle")))
    echo = register_kind(BlockSpec(
        "ECHO", "one", "scale", lambda g, b: f"n{int(g.node[b])}.echo", coefficient=lambda v: v.astype(float),
        latency=lambda v: np.full(v.shape, 2, dtype=np.int64), value="gain", carrier=True,
        dot_label=lambda g, b, feeder: f"echo {float(g.value[b]):g}", dot_shape=dict(shape="octagon")))
    yield negate, echo
    unregister_kind(echo)
    unregister_kind(negate)


def _observer(kinds_on_path, value=0.0):
    """A plant with A = 0, B = 0 whose input only observes: u_0 = path(w_0), path a chain of blocks."""
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=1, n_nodes=1, A=[[0.0]], B=[[0.0]]))
    plant = b.add_block(BlockKind.PLANT, -1)
    prev = b.add_block(BlockKind.DIST_SENSOR, 0, index=0)
    b.connect(plant, prev, src_port=1)
    blocks = []
    for kind in kinds_on_path:
        blk = b.add_block(kind, 0, value=value)
        b.connect(prev, blk)
        blocks.append(blk)
        prev = blk
    act = b.add_block(BlockKind.ACTUATOR, 0, index=0)
    b.connect(prev, act)
    b.connect(act, plant, dst_port=0)
    return b.build(), blocks


@pytest.mark.parametrize("executor", EXECUTORS)
def test_both_executors_run_a_registered_kind_as_declared(kinds, executor):
    negate, echo = kinds
    graph, _ = _observer([negate, echo], value=0.5)
    w = np.random.default_rng(1).normal(size=(8, 1))
    u = simulate(graph, w, executor=executor).u[:, 0]
    # u(t) = 0.5 * (-w(t - 2)): the declared coefficients and the declared two-step latency
    np.testing.assert_allclose(u, np.r_[0.0, 0.0, -0.5 * w[:-2, 0]], rtol=0, atol=close(w))


def test_the_schedule_and_the_structural_trace_read_the_declarations(kinds):
    negate, echo = kinds
    graph, (neg, ech) = _observer([negate, echo], value=0.5)
    scheduled = np.concatenate(delay_free_schedule(graph))
    assert neg in scheduled and ech not in scheduled       # ECHO outputs stored state, NEGATE does not
    assert list(graph.latency()[[neg, ech]]) == [0, 2]
    chains = trace_chains(graph)
    assert chains.root[ech] == neg and chains.lag[ech] == 2 and chains.gain[ech] == 0.5


def test_validation_applies_the_declared_inputs_and_value(kinds):
    negate, echo = kinds
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=0, n_nodes=1))
    b.add_block(negate, 0)
    with pytest.raises(GraphError, match="negate at node 0.*has 0 inputs; it needs exactly one"):
        b.build()
    with pytest.raises(GraphError, match="echo block 2, field 'value': non-finite value"):
        _observer([echo], value=float("nan"))
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=0, n_nodes=1))
    s = b.add_block(BlockKind.SUMMER, 0)
    n = b.add_block(negate, 0)
    b.connect(s, n, sign=-1)
    with pytest.raises(GraphError, match="only summer inputs carry a sign"):
        b.build()


def test_an_algebraic_loop_through_a_registered_feedthrough_kind_is_refused(kinds):
    negate, _ = kinds
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=0, n_nodes=1))
    s = b.add_block(BlockKind.SUMMER, 0)
    n = b.add_block(negate, 0)
    b.connect(s, n)
    b.connect(n, s)
    with pytest.raises(GraphError, match="algebraic loop") as info:
        delay_free_schedule(b.build())
    assert set(info.value.cycle) == {s, n} and "n0.negate.out" in str(info.value)


def test_dot_and_json_use_the_declared_label_shape_and_name(kinds):
    negate, echo = kinds
    graph, (neg, ech) = _observer([negate, echo], value=0.5)
    source = to_dot(graph, node=0).source
    assert f'b{neg} [label="−1 (test)" id=b{neg} shape=triangle' in source
    assert f'b{ech} [label="echo 0.5" id=b{ech} shape=octagon' in source
    doc = graph_to_json(graph)
    assert doc["enums"]["kind"][negate] == "NEGATE" and doc["blocks"]["kind"][ech] == echo
    back = graph_from_json(doc)
    assert np.array_equal(back.kind, graph.kind) and back.block_name(ech) == "n0.echo"


def test_an_unregistered_kind_is_refused_by_name(kinds):
    _, echo = kinds
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=0, n_nodes=1))
    b.add_block(echo + 1, 0)
    with pytest.raises(GraphError, match=f"block kind {echo + 1} is not registered"):
        b.build()
    assert spec_of(BlockKind.GAIN).name == "GAIN"


def test_the_built_in_declarations_are_typed():
    from mesocircuit.graph.kinds import BLOCK_SPECS, Evaluation, Inputs, Part, Storage, ValueKind

    for spec in BLOCK_SPECS.values():
        assert isinstance(spec.inputs, Inputs) and isinstance(spec.evaluation, Evaluation)
        assert isinstance(spec.value, ValueKind) and isinstance(spec.part, Part)
        assert isinstance(spec.storage, Storage) and isinstance(spec.carrier, bool)
    # the strings of the enums still declare a kind; a word outside them is refused with the choices
    assert spec_of(BlockKind.LINK).storage == "link" and spec_of(BlockKind.ACTUATOR).part == "actuator"
    with pytest.raises(GraphError, match="storage 'heap' is not one of"):
        BlockSpec("BAD", "one", "scale", lambda g, b: "bad", storage="heap")


def test_memory_and_edits_count_a_registered_kind_by_its_declared_storage_and_part():
    from mesocircuit.analysis.memory import memory
    from mesocircuit.graph.edit import remove_blocks
    from mesocircuit.graph.kinds import Part, Storage

    # a two-step delay that stores its cells at the node, and a second sensor kind (physical)
    hold = register_kind(BlockSpec("HOLD2", "one", "scale", lambda g, b: f"n{int(g.node[b])}.hold2",
                                   latency=lambda v: np.full(v.shape, 2, dtype=np.int64), carrier=True,
                                   storage=Storage.CELL))
    probe = register_kind(BlockSpec("PROBE", "one", "scale", lambda g, b: f"n{int(g.node[b])}.probe",
                                    plant_port="w", part=Part.SENSOR))
    try:
        b = GraphBuilder(PlantInfo(n_states=1, n_inputs=1, n_nodes=1, A=[[0.0]], B=[[0.0]]))
        plant = b.add_block(BlockKind.PLANT, -1)
        sensor = b.add_block(probe, 0, index=0)
        b.connect(plant, sensor, src_port=1)
        held = b.add_block(hold, 0)
        b.connect(sensor, held)
        gain = b.add_block(BlockKind.GAIN, 0, value=0.5, index=0, source=0)
        b.connect(held, gain)
        total = b.add_block(BlockKind.SUMMER, 0, index=0)
        b.connect(gain, total)
        act = b.add_block(BlockKind.ACTUATOR, 0, index=0)
        b.connect(total, act)
        b.connect(act, plant, dst_port=0)
        graph = b.build()
        # one HOLD2 block is one cell block at node 0 (the pass counts blocks of cell storage)
        assert memory(graph).cells_per_node.tolist() == [1] and memory(graph).link_elements == 0
        with pytest.raises(Exception, match="sensor, actuator or the plant"):
            remove_blocks(graph, [sensor])
        # removing the gain leaves the HOLD2 unread: it goes too (a carrier), the probe stays
        pruned = remove_blocks(graph, [gain])
        assert hold not in pruned.kind.tolist() and probe in pruned.kind.tolist()
    finally:
        unregister_kind(probe)
        unregister_kind(hold)
