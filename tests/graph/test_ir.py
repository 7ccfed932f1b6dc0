"""The IR refuses malformed graphs at build time, and a built graph is frozen."""

import pickle

import numpy as np
import pytest

from mesocircuit.core.errors import GraphError
from mesocircuit.graph import BlockKind, GraphBuilder, PlantInfo


def _scalar_loop(**edit):
    """x(t+1) = x + u + w with u = -0.5 x: plant, sensor, gain, actuator."""
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=1, n_nodes=1))
    p = b.add_block(BlockKind.PLANT, -1)
    s = b.add_block(BlockKind.SENSOR, 0, index=0)
    g = b.add_block(BlockKind.GAIN, 0, value=edit.get("gain", -0.5))
    a = b.add_block(BlockKind.ACTUATOR, 0, index=0)
    b.connect(p, s, src_port=edit.get("sensor_port", 0))
    b.connect(s, g, sign=edit.get("sign", 1))
    b.connect(g, a)
    b.connect(a, p, dst_port=edit.get("plant_port", 0))
    return b, (p, s, g, a)


def test_a_valid_graph_builds_frozen_and_pickles():
    b, _ = _scalar_loop()
    g = b.build()
    assert g.n_blocks == 4 and g.n_edges == 4
    with pytest.raises(ValueError):
        g.value[2] = 1.0  # arrays are read-only
    clone = pickle.loads(pickle.dumps(g))
    assert np.array_equal(clone.value, g.value) and clone.plant.n_states == 1


@pytest.mark.parametrize("edit, message", [
    (dict(gain=float("nan")), "non-finite"),
    (dict(sign=-1), "only summer inputs carry a sign"),
    (dict(sensor_port=1), "state sensor must read a plant x port"),
    (dict(plant_port=-1), "names no input port"),
    (dict(plant_port=3), "field 'dst_port': plant input 3 is out of range"),
])
def test_malformed_graphs_are_refused_with_the_reason(edit, message):
    b, _ = _scalar_loop(**edit)
    with pytest.raises(GraphError, match=message):
        b.build()


def test_a_block_without_its_input_is_refused():
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=1, n_nodes=1))
    b.add_block(BlockKind.GAIN, 0, value=1.0)
    with pytest.raises(GraphError, match="has 0 inputs; it needs exactly one"):
        b.build()


def test_two_drivers_of_one_actuator_port_are_refused():
    b, (p, s, g, a) = _scalar_loop()
    a2 = b.add_block(BlockKind.ACTUATOR, 0, index=0)
    g2 = b.add_block(BlockKind.GAIN, 0, value=1.0)
    b.connect(s, g2)
    b.connect(g2, a2)
    b.connect(a2, p, dst_port=0)
    with pytest.raises(GraphError, match="driven by 2 edges"):
        b.build()


def test_infinite_link_latency_is_refused():
    b, (p, s, g, a) = _scalar_loop()
    link = b.add_block(BlockKind.LINK, 0, value=float("inf"))
    b.connect(s, link)
    with pytest.raises(GraphError, match="latency inf"):
        b.build()


def test_summer_ports_are_numbered_in_the_order_edges_were_added():
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=1, n_nodes=1))
    p = b.add_block(BlockKind.PLANT, -1)
    s = b.add_block(BlockKind.SENSOR, 0, index=0)
    d = b.add_block(BlockKind.DELAY, 0)
    summer = b.add_block(BlockKind.SUMMER, 0)
    b.connect(p, s)
    b.connect(s, summer, sign=1)
    b.connect(s, d)
    b.connect(d, summer, sign=-1)
    g = b.build()
    into = np.flatnonzero(g.dst == summer)
    assert g.dst_port[into].tolist() == [0, 1] and g.sign[into].tolist() == [1, -1]
    with pytest.raises(GraphError, match="already built"):
        b.build()
