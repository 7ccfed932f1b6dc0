"""Sensing is its own block kind (SENSE): a state reaching its own node's controller s steps late. It is
part of sensing (not a link between nodes), its s steps are memory, every pass reads it from the kind
table, and a graph without one is written exactly as before (files and reports list SENSE only where a
graph holds one)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from mesocircuit.analysis import analyze, classify_edges, memory
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InputError
from mesocircuit.graph.edit import remove_blocks
from mesocircuit.graph.export_dot import to_dot
from mesocircuit.graph.export_json import graph_from_json, graph_to_json
from mesocircuit.graph.ir import BlockKind, Role
from mesocircuit.graph.kinds import kind_names, spec_of
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

S = 2


@pytest.fixture(scope="module")
def late():
    """The paper's ring with sensing delay s = 2 (no locality: d = 2 is infeasible with s = 2)."""
    return synthesize(ring(), SynthesisProblem(method="sls", locality=None, comm_speed=1, horizon=20, sense_delay=S))


@pytest.fixture(scope="module")
def patch(late):
    return compile_maps(late)


def test_each_state_is_sensed_through_one_sense_block_and_no_link_plays_that_part(patch):
    g = patch.graph
    sense = np.flatnonzero(g.kind == BlockKind.SENSE)
    assert sense.size == g.n_states and np.all(g.value[sense] == S)
    assert not np.any((g.kind == BlockKind.LINK) & (g.role == Role.SENSE))
    spec = spec_of(BlockKind.SENSE)
    assert spec.part == "sensor" and spec.storage == "link" and not spec.joins_nodes
    assert spec_of(BlockKind.LINK).joins_nodes


def test_its_steps_are_memory_but_it_sends_nothing_between_nodes(patch, late):
    mem = memory(patch.graph)
    no_delay = compile_maps(synthesize(ring(), SynthesisProblem(method="sls", locality=None, comm_speed=1, horizon=20)))
    g = patch.graph
    links = np.flatnonzero(g.kind == BlockKind.LINK)
    # the link elements are the links' latencies plus s per state; only links count as signals sent
    assert mem.link_elements == int(g.value[links].sum()) + S * g.n_states
    assert mem.signals_per_step == links.size == memory(no_delay.graph).signals_per_step
    # the network drawing counts links in per node, and a sensing delay is none of them
    per_node = np.bincount(g.node[links], minlength=g.n_nodes)
    drawn = dict(re.findall(r'node(\d+) \[label="[^"]*links in: (\d+)', to_dot(g).source))
    assert {int(i): int(c) for i, c in drawn.items()} == dict(enumerate(per_node.tolist()))


def test_an_ablation_cannot_remove_the_sensing_delay(patch):
    b = int(np.flatnonzero(patch.graph.kind == BlockKind.SENSE)[0])
    with pytest.raises(InputError, match="sensor, actuator or the plant"):
        remove_blocks(patch.graph, [b])


def test_plant_model_with_a_sensing_delay_classifies_as_the_compiler_meant(late):
    """The measurement reaches the plant model's delta-hat (forward) and its prediction through the sensing
    delay: the edge into it takes the sensor's class, so structure and intent agree."""
    compiled = compile_maps(late, realization="plant-model")
    cls = classify_edges(compiled.graph)              # raises ClassificationMismatch on disagreement
    g = compiled.graph
    into_sense = np.flatnonzero(g.kind[g.dst] == BlockKind.SENSE)
    assert into_sense.size == g.n_states and np.all(cls.edge_class[into_sense] == g.intent[into_sense])
    report = analyze(g, compiled.maps)
    assert report.causality.ok and report.realization.max_error <= 1e-9


def test_files_and_reports_list_sense_only_where_a_graph_has_one(patch, paper_graph):
    plain = paper_graph
    assert "SENSE" not in graph_to_json(plain)["enums"]["kind"]
    assert "SENSE" not in analyze(plain).to_dict()["graph"]["blocks"]
    doc = graph_to_json(patch.graph)
    assert doc["enums"]["kind"] == kind_names()[:BlockKind.SENSE + 1]
    assert analyze(patch.graph).to_dict()["graph"]["blocks"]["SENSE"] == patch.graph.n_states


def test_a_file_written_when_sensing_was_a_link_reads_back_with_the_sense_kind(patch):
    doc = graph_to_json(patch.graph)
    old = {**doc, "enums": {**doc["enums"], "kind": doc["enums"]["kind"][:BlockKind.SENSE]},
           "blocks": {**doc["blocks"], "kind": [BlockKind.LINK if k == BlockKind.SENSE else k
                                                for k in doc["blocks"]["kind"]]}}
    back = graph_from_json(old)
    assert np.array_equal(back.kind, patch.graph.kind)
    assert memory(back).total == memory(patch.graph).total
