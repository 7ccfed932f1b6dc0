"""Only GraphBuilder.build() makes a SignalGraph, so every graph a pass sees has been validated once, and
its provenance is the one given to build() (the compiler hands the realization error over there)."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from mesocircuit.core.errors import GraphError
from mesocircuit.graph import GraphBuilder, PlantInfo
from mesocircuit.graph.ir import BlockKind, EdgeClass, SignalGraph
from mesocircuit.graph.meta import Provenance


def _builder() -> GraphBuilder:
    """x_0 -> gain 0.5 -> u_0 on a one-state plant."""
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=1, n_nodes=1, A=[[0.5]], B=[[1.0]]))
    plant = b.add_block(BlockKind.PLANT, -1)
    sensor = b.add_block(BlockKind.SENSOR, 0, index=0, source=0)
    gain = b.add_block(BlockKind.GAIN, 0, value=0.5, index=0, source=0)
    act = b.add_block(BlockKind.ACTUATOR, 0, index=0)
    b.connect(plant, sensor, src_port=0, intent=EdgeClass.PLANT)
    b.connect(sensor, gain)
    b.connect(gain, act)
    b.connect(act, plant, dst_port=0, intent=EdgeClass.PLANT)
    return b


def test_a_graph_made_any_other_way_than_by_the_builder_is_refused():
    graph = _builder().build()
    columns = {f.name: getattr(graph, f.name) for f in dataclasses.fields(graph)}
    with pytest.raises(GraphError, match="only by GraphBuilder.build"):
        SignalGraph(**columns)
    # a bad value slipped in around the check: refused before any pass could see it
    with pytest.raises(GraphError, match="only by GraphBuilder.build"):
        dataclasses.replace(graph, value=np.array([0.0, 0.0, np.nan, 0.0]))


def test_a_changed_copy_goes_through_the_builder_check():
    graph = _builder().build()
    with pytest.raises(GraphError, match="non-finite"):
        graph.rebuilt(value=np.array([0.0, 0.0, np.inf, 0.0]))
    halved = graph.rebuilt(value=np.array([0.0, 0.0, 0.25, 0.0]))
    assert halved.value[2] == 0.25 and graph.value[2] == 0.5 and not halved.value.flags.writeable
    with pytest.raises(GraphError, match="not a block or edge column"):
        graph.rebuilt(gain=1.0)


def test_provenance_reaches_the_graph_from_build_and_nothing_patches_the_builder():
    given = Provenance(method="lqr", horizon=1, tol=1e-10, gains_dropped=3, realization_error=2e-12)
    b = _builder()
    with pytest.raises(AttributeError):
        b.provenance = given
    graph = b.build(given)
    assert graph.provenance is given
    assert graph.rebuilt().provenance is given and graph.thaw().build().provenance is given
    with pytest.raises(GraphError, match="needs a Provenance"):
        _builder().build({"method": "lqr"})
    # a graph still travels to worker processes
    back = pickle.loads(pickle.dumps(graph))
    assert np.array_equal(back.value, graph.value) and back.provenance == given


def test_the_compiler_gives_build_the_realization_error_it_reports(paper_compiled):
    graph = paper_compiled.graph
    assert graph.provenance.realization_error == paper_compiled.realization_error
    assert graph.provenance.gains_dropped == paper_compiled.gains_dropped
