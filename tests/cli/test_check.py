"""`mesocircuit check` as a user runs it: every file that is not a graph is named for what it is (exit 2,
one line, what to pass instead); a rejected graph names the edge and the field; causality reports count
every kind of violation and print at most 10 of them; the report's problem line shows only the
parameters its method uses."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "examples" / "paper_ring.toml"


def mesocircuit(*args):
    return subprocess.run([sys.executable, "-m", "mesocircuit.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=300)


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    out = tmp_path_factory.mktemp("check")
    proc = mesocircuit("compile", SPEC, "--quiet", "--json", out / "report.json", "--maps", out / "maps.npz",
                       "--dot", out / "ring.dot", "--graph-json", out / "graph.json")
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.parametrize("name, what", [
    ("report.json", "a mesocircuit report"),
    ("maps.npz", "a NumPy .npz archive"),
    ("ring.dot", "a DOT drawing"),
])
def test_check_names_each_non_graph_output_of_compile(outputs, name, what):
    proc = mesocircuit("check", outputs / name)
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and "Traceback" not in line and "codec" not in line
    assert what in line and "not a graph" in line and "--graph-json" in line


def test_check_on_a_spec_file_says_to_compile_it_first():
    proc = mesocircuit("check", SPEC)
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and "a spec file (TOML)" in line and "compile" in line


def test_check_on_other_files_says_what_they_are(tmp_path):
    (tmp_path / "data.json").write_text(json.dumps({"x": [1, 2]}))
    (tmp_path / "blob.bin").write_bytes(bytes(range(256)) * 4)
    for path, what in ((tmp_path / "data.json", "without a mesocircuit graph schema"),
                       (tmp_path / "blob.bin", "a binary file"), (tmp_path, "a folder")):
        proc = mesocircuit("check", path)
        assert proc.returncode == 2 and what in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("field, index, value, expect", [
    ("sign", 5, 3, "field 'sign'"),
    ("dst_port", 5, 99, "field 'dst_port'"),
    ("src", 5, 10**6, "field 'src'"),
])
def test_a_rejected_graph_names_the_edge_and_the_field(outputs, tmp_path, field, index, value, expect):
    data = json.loads((outputs / "graph.json").read_text())
    data["edges"][field][index] = value
    (tmp_path / "bad.json").write_text(json.dumps(data))
    proc = mesocircuit("check", tmp_path / "bad.json")
    assert proc.returncode == 2
    assert f"edge {index}" in proc.stderr and expect in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def _edited_graph(outputs, tmp_path, edit):
    from mesocircuit.graph.export_json import read_graph_json, write_graph_json

    graph = read_graph_json(outputs / "graph.json")
    builder = graph.thaw()
    edit(graph, builder)
    write_graph_json(builder.build(), tmp_path / "edited.json")
    return tmp_path / "edited.json"


def _miswire_r_gains(count):
    """`count` R(k) gains (k >= 3) that record lag k - 1 but are wired to the lag-1 cell: lag mismatches."""
    from mesocircuit.graph import BlockKind, EdgeClass, Role

    def edit(g, b):
        cells = g.blocks_of(BlockKind.DELAY)
        xhat = np.flatnonzero(g.role == Role.XHAT)
        for i in range(count):
            node = i % g.n_nodes
            cell = int(cells[(g.node[cells] == node) & (g.source[cells] == node) & (g.lag[cells] == 1)][0])
            gain = b.add_block(BlockKind.GAIN, node, role=Role.R_GAIN, value=0.1, index=node, source=node,
                               k=3 + i // g.n_nodes, lag=2 + i // g.n_nodes)
            b.connect(cell, gain, intent=EdgeClass.PREDICTIVE_IFP)
            b.connect(gain, int(xhat[g.index[xhat] == node][0]), intent=EdgeClass.PREDICTIVE_IFP)
    return edit


def test_lag_mismatches_alone_are_counted_in_the_header(outputs, tmp_path):
    proc = mesocircuit("check", _edited_graph(outputs, tmp_path, _miswire_r_gains(3)))
    assert proc.returncode == 4
    header = next(line for line in proc.stdout.splitlines() if "VIOLATED" in line)
    assert "0 algebraic loop(s), 0 unavailable read(s), 3 lag mismatch(es)" in header
    assert proc.stdout.count("lag mismatch:") == 3 and "more" not in proc.stdout


def test_at_most_ten_violations_are_printed_and_the_json_has_all(outputs, tmp_path):
    path = _edited_graph(outputs, tmp_path, _miswire_r_gains(24))
    proc = mesocircuit("check", path, "--json", tmp_path / "check.json")
    assert proc.returncode == 4
    assert proc.stdout.count("    - ") == 10
    assert "and 14 more" in proc.stdout
    report = json.loads((tmp_path / "check.json").read_text())
    assert report["causality"]["n_lag_mismatch"] == 24 and len(report["causality"]["violations"]) == 24


def test_the_lqr_problem_line_shows_no_locality_or_delay_parameters():
    proc = mesocircuit("compile", SPEC, "--quiet", "--method", "lqr")
    assert proc.returncode == 0, proc.stderr
    line = next(line for line in proc.stdout.splitlines() if line.strip().startswith("problem"))
    assert "lqr" in line
    for used_by_others in ("d =", "c =", "a =", "truncated", "FIR"):
        assert used_by_others not in line
    sls = mesocircuit("compile", SPEC, "--quiet")
    line = next(line for line in sls.stdout.splitlines() if line.strip().startswith("problem"))
    assert all(part in line for part in ("d = 2", "c = 1", "a = 0", "truncated"))


def test_the_health_line_names_its_method_and_the_residual_its_norm(outputs):
    proc = mesocircuit("compile", SPEC, "--quiet")
    # the tolerance dropped gains: the health of the compiled loop says where its kept gains violate
    # feasibility and that it solved the implemented polynomial (issue 21: health of what was compiled)
    assert "||Delta_T||_F" in proc.stdout and "method: the kept gains violate feasibility at k = " in proc.stdout
    report = json.loads((outputs / "report.json").read_text())
    assert report["health"]["residual_norm_kind"] == "frobenius"
    assert report["health"]["exact"] is True and "companion" in report["health"]["note"]


def test_check_refuses_a_negative_lag_and_a_boolean_block_id(outputs, tmp_path):
    """A hand edit that NumPy would take silently (true reads as 1, -3 fits int16) is refused by name."""
    doc = json.loads((outputs / "graph.json").read_text())
    doc["blocks"]["lag"][5] = -3
    (tmp_path / "lag.json").write_text(json.dumps(doc))
    doc["blocks"]["lag"][5] = -1
    doc["edges"]["dst"][0] = True
    (tmp_path / "id.json").write_text(json.dumps(doc))
    for name, words in (("lag.json", ["blocks.lag", "block 5", "lag -3"]), ("id.json", ["edges.dst", "true"])):
        proc = mesocircuit("check", tmp_path / name)
        line = proc.stderr.strip()
        assert proc.returncode == 2 and "\n" not in line and name in line, proc.stderr
        assert all(word in line for word in words), line
