"""Plants from files: .npz and .mat give the same maps as the same plant built in Python, the
defaults (one state per node, actuators at the node B drives, topology from A's coupling) hold, and
every malformed file is refused with one message naming the array and what is wrong."""

import zipfile
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize
from mesocircuit.io.graph_files import load_edge_graph, plant_from_edge_file
from mesocircuit.io.plant_files import load_plant_file, save_plant_npz
from mesocircuit.io.plant_matrices import plant_from_matrices
from mesocircuit.synthesis.swing import swing_plant

PROBLEM = SynthesisProblem(locality=2, comm_speed=1, horizon=8)


def _swing6():
    rng = np.random.default_rng(7)
    return swing_plant(nx.cycle_graph(6), inertia=rng.uniform(2, 6, 6), damping=rng.uniform(0.5, 1.5, 6), dt=0.2,
                       generators=[0, 2, 4])


def _same_maps(a, b):
    for k in range(len(a.R)):
        assert (a.R[k] != b.R[k]).nnz == 0 and (a.M[k] != b.M[k]).nnz == 0, f"element {k} differs"
    assert a.h2_cost == b.h2_cost


@pytest.mark.parametrize("layout", ["npz-dense", "npz-sparse", "mat-dense", "mat-sparse"])
def test_file_plant_gives_the_maps_of_the_python_plant(tmp_path, layout):
    plant = _swing6()
    A, B = (plant.A, plant.B) if layout.endswith("sparse") else (plant.A.toarray(), plant.B.toarray())
    if layout.startswith("npz"):
        path = tmp_path / "swing.npz"
        save_plant_npz(path, A, B, state_node=plant.state_node, dt=0.2)
    else:
        path = tmp_path / "swing.mat"
        to_mat = (lambda M: sp.csc_matrix(M)) if layout.endswith("sparse") else (lambda M: M)
        scipy.io.savemat(path, {"A": to_mat(A), "B": to_mat(B), "state_node": plant.state_node.astype(float)})
    loaded = load_plant_file(path)
    # the defaults rebuild what swing_plant states explicitly: actuators at the generator buses and
    # the topology of the lines (A couples exactly the neighbouring buses)
    assert loaded.actuator_node.tolist() == plant.actuator_node.tolist()
    assert sorted(map(sorted, loaded.topology.edges)) == sorted(map(sorted, plant.topology.edges))
    _same_maps(synthesize(plant, PROBLEM), synthesize(loaded, PROBLEM))


def test_defaults_one_state_per_node_and_topology_from_A(tmp_path):
    paper = ring()
    path = tmp_path / "ring.npz"
    np.savez(path, A=paper.A.toarray(), B=paper.B.toarray())
    loaded = load_plant_file(path)
    assert loaded.state_node.tolist() == list(range(8))
    assert loaded.actuator_node.tolist() == [0, 2, 4, 6]
    assert nx.utils.graphs_equal(loaded.topology, paper.topology)
    assert loaded.name == "ring"


def test_explicit_edges_and_labels_are_kept(tmp_path):
    paper = ring()
    path = tmp_path / "ring.npz"
    edges = np.array(list(nx.path_graph(8).edges))  # a topology sparser than A's coupling
    labels = np.array([f"bus{i}" for i in range(8)])
    save_plant_npz(path, paper.A, paper.B, edges=edges, node_labels=labels)
    loaded = load_plant_file(path)
    assert sorted(loaded.topology.edges) == sorted(map(tuple, edges.tolist()))
    assert loaded.node_labels == tuple(labels.tolist())


def _write(tmp_path, name, **arrays):
    path = tmp_path / name
    np.savez(path, **arrays)
    return path


def _huge_header(tmp_path):
    """An .npz whose A header claims 10^5 x 10^5 doubles (80 GB) but holds no data."""
    path = tmp_path / "huge.npz"
    with zipfile.ZipFile(path, "w") as zf:
        with zf.open("A.npy", "w") as fh:
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False,
                                                      "shape": (100000, 100000)})
        with zf.open("B.npy", "w") as fh:
            np.lib.format.write_array(fh, np.ones((2, 1)))
    return path


I2 = np.eye(2) * 0.5
MALFORMED = {
    # case: (arrays or builder, words the one message must contain)
    "A not square": (dict(A=np.ones((2, 3)) * 0.5, B=np.ones((2, 1))), ["A", "shape (2, 3)", "square"]),
    "B rows": (dict(A=I2, B=np.ones((3, 1))), ["B", "shape (3, 1)", "2 rows"]),
    "NaN in A": (dict(A=np.array([[0.5, np.nan], [0, 0.5]]), B=np.ones((2, 1))), ["A", "NaN", "(0, 1)"]),
    "inf in B": (dict(A=I2, B=np.array([[np.inf], [1.0]])), ["B", "NaN or inf", "(0, 0)"]),
    "state_node out of range": (dict(A=I2, B=np.eye(2), state_node=np.array([0, -1])), ["state_node", "-1"]),
    "state_node too short": (dict(A=I2, B=np.eye(2), state_node=np.array([0])), ["state_node", "1 entries", "2"]),
    "node without state": (dict(A=np.eye(3) * 0.5, B=np.eye(3), state_node=np.array([0, 0, 2])),
                           ["state_node", "node(s) [1]", "without a state"]),
    "continuous-time A": (dict(A=np.array([[-1.0, 1.0], [0.0, -2.0]]), B=np.eye(2)),
                          ["A", "continuous-time", "does not guess", "c2d"]),
    "dt = 0": (dict(A=I2, B=np.eye(2), dt=np.array(0.0)), ["dt = 0", "continuous-time", "discretize"]),
    "object array": (dict(A=np.array([None, 1], dtype=object), B=np.eye(2)), ["'A'", "pickle"]),
    "no B": (dict(A=I2), ["no array named 'B'"]),
    "zero B column": (dict(A=I2, B=np.array([[1.0, 0.0], [0.0, 0.0]])), ["B[:, 1]", "all zero"]),
    "ambiguous B column": (dict(A=I2, B=np.ones((2, 1))), ["B[:, 0]", "ambiguous", "actuator_node"]),
    "actuator_node out of range": (dict(A=I2, B=np.eye(2), actuator_node=np.array([0, 5])), ["actuator_node[1] = 5"]),
    "edges shape": (dict(A=I2, B=np.eye(2), edges=np.array([0, 1, 1])), ["edges", "k x 2"]),
    "edges out of range": (dict(A=I2, B=np.eye(2), edges=np.array([[0, 3]])), ["edges[0]", "[0, 3]"]),
    "complex A": (dict(A=I2 + 1j, B=np.eye(2)), ["A", "complex"]),
    "sparse A broken": (dict(A__format=np.array("csr"), A__shape=np.array([2, 2]), A__data=np.ones(2),
                             A__indices=np.array([0, 7]), A__indptr=np.array([0, 1, 2]), B=np.eye(2)),
                        ["sparse A", "malformed"]),
    "huge header": (_huge_header, ["'A'", "(100000, 100000)", "more than"]),
}


def malformed_file(tmp_path, case):
    spec, _ = MALFORMED[case]
    return spec(tmp_path) if callable(spec) else _write(tmp_path, "bad.npz", **spec)


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_file_is_one_message_naming_the_array(tmp_path, case):
    path = malformed_file(tmp_path, case)
    with pytest.raises(InputError) as info:
        load_plant_file(path)
    message = str(info.value)
    assert "\n" not in message
    for word in MALFORMED[case][1]:
        assert word in message, f"{case}: '{word}' missing from: {message}"


def test_mat_v73_or_foreign_files_are_refused(tmp_path):
    path = tmp_path / "plant.mat"
    path.write_bytes(b"not a MATLAB file at all" * 10)
    with pytest.raises(InputError, match="not a readable .mat file|could not be read"):
        load_plant_file(path)
    other = tmp_path / "plant.csv"
    other.write_text("1,2\n")
    with pytest.raises(InputError, match=r"\.npz \(NumPy\) or \.mat"):
        load_plant_file(other)


def test_plant_from_matrices_names_python_arrays():
    with pytest.raises(InputError, match="state_node has 3 entries but 2 were expected"):
        plant_from_matrices(np.eye(2), np.eye(2), state_node=[0, 1, 1])


# ---------------------------------------------------------------- graph files

def _ring_edges(tmp_path, fmt):
    graph = nx.cycle_graph(8)
    for u, v in graph.edges:
        graph.edges[u, v]["weight"] = 1.0
    path = tmp_path / f"ring.{fmt}"
    if fmt == "csv":
        path.write_text("source,target,weight\n" + "".join(f"{u},{v},1\n" for u, v in graph.edges))
    elif fmt == "tsv":
        path.write_text("".join(f"{u}\t{v}\n" for u, v in graph.edges))
    elif fmt == "graphml":
        nx.write_graphml(graph, path)
    else:
        nx.write_gml(nx.relabel_nodes(graph, str), path)
    return path


@pytest.mark.parametrize("fmt", ["csv", "tsv", "graphml", "gml"])
def test_graph_files_give_the_paper_ring(tmp_path, fmt):
    plant = plant_from_edge_file(_ring_edges(tmp_path, fmt), actuated="even", spectral_radius=1.8, self_weight=1.0)
    paper = ring()
    assert nx.utils.graphs_equal(plant.topology, paper.topology)
    assert abs(plant.A - paper.A).max() < 1e-12
    assert plant.node_labels == tuple(range(8))


def test_graph_file_labels_are_kept_for_display(tmp_path):
    path = tmp_path / "buses.csv"
    path.write_text("north,south\nsouth,east\neast,north\n")
    graph = load_edge_graph(path)
    plant = plant_from_edge_file(path, actuated="all", self_weight=0.5)
    assert set(graph.nodes) == {"north", "south", "east"}
    assert plant.node_labels == ("east", "north", "south")  # indices follow sorted labels


@pytest.mark.parametrize("text, words", [
    ("0,1,heavy\n", ["weight 'heavy'"]),
    ("0,1,2,3\n", ["4 field(s)"]),
    ("0,1,nan\n", ["weights must be finite"]),
])
def test_malformed_edge_files(tmp_path, text, words):
    path = tmp_path / "bad.csv"
    path.write_text("source,target,weight\n" + text)
    with pytest.raises(InputError) as info:
        load_edge_graph(path)
    for word in words:
        assert word in str(info.value)


# ---------------------------------------------------------------- through the command line

def _compile(capsys, *args):
    from mesocircuit.cli import main

    code = main(["compile", "--quiet", *map(str, args)])
    return code, capsys.readouterr()


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_file_on_the_command_line_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, case):
    path = malformed_file(tmp_path, case)
    out = tmp_path / "out"
    code, cap = _compile(capsys, "--plant", "matrices", "--matrices", path, "--json", out / "r.json",
                         "--dot", out / "r.dot")
    assert code == 2
    assert len(cap.err.strip().splitlines()) == 1 and "plant.file" in cap.err and "--matrices" in cap.err
    assert cap.out == "" and not out.exists()


def test_spec_kind_matrices_reads_the_file_relative_to_the_spec(tmp_path, capsys):
    from mesocircuit.spec import load_spec

    plant = _swing6()
    (tmp_path / "data").mkdir()
    save_plant_npz(tmp_path / "data" / "swing.npz", plant.A, plant.B, state_node=plant.state_node)
    spec_path = tmp_path / "swing.toml"
    spec_path.write_text('[plant]\nkind = "matrices"\nfile = "data/swing.npz"\n\n[synthesis]\nhorizon = 8\n'
                         'locality = 2\ncomm_speed = 1\n')
    spec = load_spec(spec_path)
    assert spec.plant.n_states == 12 and spec.plant.n_nodes == 6 and spec.plant.name == "swing"
    _same_maps(synthesize(plant, PROBLEM), synthesize(spec.plant, PROBLEM))


def test_graph_edge_file_on_the_command_line_gives_the_paper_rings_report(tmp_path):
    from mesocircuit.pipeline import run
    from mesocircuit.spec import load_spec, spec_from_options

    paper = run(load_spec(Path(__file__).resolve().parents[2] / "examples" / "paper_ring.toml")).report
    csv = _ring_edges(tmp_path, "csv")
    from_file = run(spec_from_options(kind="graph", edges=str(csv), self_weight=1.0, spectral_radius=1.8,
                                      actuated="even", locality=2, comm_speed=1, horizon=20)).report
    assert from_file["plant"]["name"] == "ring" and paper["plant"]["name"] == "ring8"
    for part in ("pathways", "memory", "graph", "causality"):
        assert from_file[part] == paper[part], part
    for part, key in (("cost", "h2"), ("cost", "lqr"), ("cost", "normalized"), ("health", "spectral_radius")):
        assert from_file[part][key] == pytest.approx(paper[part][key], rel=1e-9)


def test_graph_flag_with_edge_file_runs_end_to_end(tmp_path, capsys):
    code, cap = _compile(capsys, "--plant", "graph", "--edges", _ring_edges(tmp_path, "graphml"), "--self-weight",
                         "1", "--spectral-radius", "1.8", "--actuated", "even", "--locality", "2", "--comm-speed", "1")
    assert code == 0, cap.err
    assert "normalized 1.03" in cap.out and "communicative IFP         32" in cap.out
    code, cap = _compile(capsys, "--plant", "graph", "--edges", tmp_path / "missing.csv")
    assert code == 2 and "edges" in cap.err and len(cap.err.strip().splitlines()) == 1
