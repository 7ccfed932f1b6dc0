"""JSON export: an exact round trip of blocks, edges and metadata, and clear errors on bad files."""

import copy
import json

import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.graph.export_json import (SCHEMA, graph_from_json, graph_to_json, read_graph_json,
                                           write_graph_json)
from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, PlantInfo, Provenance

FIELDS = ("kind", "node", "role", "value", "index", "source", "k", "lag",
          "src", "src_port", "dst", "dst_port", "sign", "intent")
PLANT_SIZES = ("n_states", "n_inputs", "n_nodes")
PROVENANCE = ("method", "horizon", "tol", "fir", "comm_speed", "act_delay", "sense_delay", "locality", "gains_dropped",
              "realization_error")


@pytest.fixture(scope="module")
def graph(paper_graph):
    return paper_graph


@pytest.fixture(scope="module")
def document(graph):
    return graph_to_json(graph)


def _through_text(doc):
    return json.loads(json.dumps(doc))


def _assert_same_graph(a, b):
    assert (a.n_blocks, a.n_edges) == (b.n_blocks, b.n_edges)
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype, f
        assert np.array_equal(x, y), f
    # floats bit for bit, not merely close
    assert np.array_equal(a.value.view(np.int64), b.value.view(np.int64))


def test_round_trip_is_exact(graph, document):
    back = graph_from_json(_through_text(document))
    _assert_same_graph(graph, back)
    for key in PLANT_SIZES:
        assert getattr(back.plant, key) == getattr(graph.plant, key), key
    for key in PROVENANCE:
        want, got = getattr(graph.provenance, key), getattr(back.provenance, key)
        assert got == want and type(got) is type(want), key
    assert back.provenance == graph.provenance
    for key in ("state_node", "actuator_node"):
        assert np.array_equal(getattr(back.plant, key), getattr(graph.plant, key))
    for key in ("A", "B"):
        a, b = getattr(graph.plant, key), getattr(back.plant, key)
        assert sp.issparse(b) and a.shape == b.shape
        assert np.array_equal(a.toarray().view(np.int64), b.toarray().view(np.int64))
    assert document["omitted_meta"] == ["maps"]


def test_document_is_columnar_and_names_its_schema(graph, document):
    assert document["schema"] == SCHEMA == "mesocircuit.graph/1"
    assert document["blocks"]["count"] == graph.n_blocks == len(document["blocks"]["kind"])
    assert document["edges"]["count"] == graph.n_edges == len(document["edges"]["intent"])
    assert document["enums"]["kind"][int(BlockKind.GAIN)] == "GAIN"
    assert document["enums"]["intent"][int(EdgeClass.COMMUNICATIVE_IFP)] == "COMMUNICATIVE_IFP"
    assert set(document["meta"]["A"]) == {"format", "shape", "row", "col", "data"}


def test_file_round_trip(graph, tmp_path):
    path = tmp_path / "ring.json"
    path.write_text("old")
    assert write_graph_json(graph, path) == path
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ring.json"]

    def strict(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    json.loads(path.read_text(), parse_constant=strict)
    _assert_same_graph(graph, read_graph_json(path))


def test_round_tripped_graph_still_executes(graph):
    execute = pytest.importorskip("mesocircuit.graph.execute")
    back = graph_from_json(_through_text(graph_to_json(graph)))
    w = np.zeros((25, graph.n_states))
    w[0, 3] = 1.0
    want, got = execute.simulate(graph, w), execute.simulate(back, w)
    assert np.array_equal(want.x, got.x) and np.array_equal(want.u, got.u)


def test_non_finite_meta_float_stays_strict_json(tmp_path):
    b = GraphBuilder(PlantInfo(n_states=0, n_inputs=0, n_nodes=1),
                     Provenance(method="sls", realization_error=float("inf")))
    b.add_block(BlockKind.DELAY, 0)
    b.add_block(BlockKind.DELAY, 0)
    b.connect(0, 1)
    b.connect(1, 0)
    g = b.build()
    doc = graph_to_json(g)
    assert doc["meta"]["realization_error"] == {"nonfinite": "inf"}
    write_graph_json(g, tmp_path / "g.json")
    assert read_graph_json(tmp_path / "g.json").provenance.realization_error == float("inf")


def test_a_hand_built_graph_records_no_provenance_and_reads_back_without_one():
    b = GraphBuilder(PlantInfo(n_states=1, n_inputs=0, n_nodes=2))
    b.add_block(BlockKind.SUMMER, 1)
    doc = graph_to_json(b.build())
    # no method: nothing about the synthesis is written (a null locality would read as "no locality")
    assert set(doc["meta"]) == {"n_states", "n_inputs", "n_nodes"}
    back = graph_from_json(_through_text(doc))
    assert back.provenance == Provenance() and back.method is None
    assert back.plant.state_node is None and back.plant.A is None


@pytest.mark.parametrize("key, value, needle", [
    ("n_states", 10**30, "meta.n_states"), ("method", "foo", "meta.method"), ("state_node", [0], "meta.state_node"),
    ("horizon", -1, "meta.horizon"), ("colour", "red", "meta.colour"), ("tol", 2.0, "meta.tol"),
])
def test_bad_metadata_is_named_by_its_key(document, key, value, needle):
    doc = copy.deepcopy(document)
    doc["meta"][key] = value
    with pytest.raises(InputError, match=needle):
        graph_from_json(doc)


def test_missing_sizes_are_named(document):
    for key in ("n_states", "n_inputs", "n_nodes"):
        doc = copy.deepcopy(document)
        del doc["meta"][key]
        with pytest.raises(InputError, match=f"missing key 'meta.{key}'"):
            graph_from_json(doc)


def test_blocks_outside_the_plant_are_named(document):
    doc = copy.deepcopy(document)
    doc["blocks"]["node"][5] = doc["meta"]["n_nodes"]
    with pytest.raises(InputError, match="'blocks.node'.*block 5"):
        graph_from_json(doc)


@pytest.mark.parametrize("path", ["schema", "enums", "blocks", "edges", "meta", "blocks.count", "blocks.kind",
                                  "blocks.value", "edges.dst_port", "edges.intent", "enums.role"])
def test_missing_key_is_named(document, path):
    doc = copy.deepcopy(document)
    *parents, last = path.split(".")
    target = doc
    for p in parents:
        target = target[p]
    del target[last]
    with pytest.raises(InputError, match=f"missing key '{path}'"):
        graph_from_json(doc)


def test_wrong_schema_is_named(document):
    doc = dict(document, schema="mesocircuit.graph/0")
    with pytest.raises(InputError, match="'schema'.*mesocircuit.graph/1"):
        graph_from_json(doc)
    with pytest.raises(InputError, match="'schema'"):
        graph_from_json([])


def test_bad_columns_are_named(document):
    doc = copy.deepcopy(document)
    doc["blocks"]["lag"] = doc["blocks"]["lag"][:-1]
    with pytest.raises(InputError, match="'blocks.lag' has"):
        graph_from_json(doc)
    doc = copy.deepcopy(document)
    doc["edges"]["sign"][0] = "plus"
    with pytest.raises(InputError, match="'edges.sign'"):
        graph_from_json(doc)
    doc = copy.deepcopy(document)
    doc["enums"]["kind"][0] = "SENSOR_V2"
    with pytest.raises(InputError, match="'enums.kind'.*SENSOR_V2"):
        graph_from_json(doc)
    doc = copy.deepcopy(document)
    doc["meta"]["A"]["row"][0] = 99
    with pytest.raises(InputError, match="'meta.A.row'"):
        graph_from_json(doc)


def test_structurally_broken_graph_is_an_input_error(document):
    doc = copy.deepcopy(document)
    doc["edges"]["dst"][0] = doc["blocks"]["count"] + 5
    with pytest.raises(InputError, match="not a valid signal-flow graph"):
        graph_from_json(doc)


def test_unreadable_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="no graph file"):
        read_graph_json(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": ')
    with pytest.raises(InputError, match="line 1"):
        read_graph_json(bad)


def test_node_labels_a_user_gave_reach_the_graph_its_file_and_its_drawing(tmp_path):
    """Names from a plant's node_labels are kept by the compiler, written to the graph JSON, read back,
    and shown in a node's drawing ("node 1 (pump)"); a plant without names writes no labels."""
    import numpy as np

    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.graph.export_dot import to_dot
    from mesocircuit.graph.export_json import read_graph_json, write_graph_json
    from mesocircuit.synthesis import SynthesisProblem, synthesize
    from mesocircuit.io.plant_matrices import plant_from_matrices

    A = 0.5 * (np.eye(3) + np.eye(3, k=1) + np.eye(3, k=-1))
    plant = plant_from_matrices(A, np.eye(3), node_labels=["tank", "pump", "valve"], name="labelled")
    compiled = compile_maps(synthesize(plant, SynthesisProblem(method="sls", locality=1, comm_speed=1, horizon=4)))
    assert compiled.graph.plant.node_labels == ("tank", "pump", "valve")
    path = write_graph_json(compiled.graph, tmp_path / "g.json")
    assert read_graph_json(path).plant.node_labels == ("tank", "pump", "valve")
    assert "pump" in to_dot(compiled.graph, node=1).source
    plain = compile_maps(synthesize(plant_from_matrices(A, np.eye(3)), SynthesisProblem(method="sls", locality=1,
                                                                                           comm_speed=1, horizon=4)))
    assert plain.graph.plant.node_labels is None
