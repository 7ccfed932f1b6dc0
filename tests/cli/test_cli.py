"""End to end: the CLI run as a user runs it (a subprocess), on the spec file and on flags."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "examples" / "paper_ring.toml"


def mesocircuit(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mesocircuit.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    proc = mesocircuit("compile", SPEC, "--json", out / "report.json", "--maps", out / "maps.npz",
                       "--dot", out / "ring.dot", "--graph-json", out / "graph.json")
    return proc, out


def test_spec_file_run_reports_the_paper_numbers(paper_run):
    proc, out = paper_run
    assert proc.returncode == 0, proc.stderr
    report = json.loads((out / "report.json").read_text())
    assert abs(report["cost"]["normalized"] - 1.037) < 0.002
    assert report["cost"]["normalized"] == pytest.approx(report["cost"]["h2"] / report["cost"]["lqr"])
    assert report["pathways"]["allowed"] == {"forward": 4, "predictive_ifp": 8, "communicative_ifp": 32}
    realized = report["pathways"]["realized"]
    assert realized["forward"] == 4 and realized["predictive_ifp"] == 8
    assert report["causality"]["ok"] is True and report["causality"]["violations"] == []
    assert report["realization"]["max_error"] <= 1e-9
    assert report["memory"]["total"] == sum(report["memory"]["per_node"]) + report["memory"]["link_elements"]
    assert report["graph"]["blocks"]["PLANT"] == 1 and report["graph"]["blocks"]["SENSOR"] == 8
    # the physical edges: one per sensor (reading x) and one per actuator (driving u)
    assert report["graph"]["edges"]["PLANT"] == report["plant"]["states"] + report["plant"]["inputs"]
    # the terminal report carries the same facts
    assert "normalized 1.037" in proc.stdout and "causality  ok" in proc.stdout


def test_maps_export_has_index_k_first_and_the_sls_initial_condition(paper_run):
    _, out = paper_run
    data = np.load(out / "maps.npz")
    R, M = data["R"], data["M"]
    assert R.shape == (21, 8, 8) and M.shape == (21, 4, 8)
    assert np.array_equal(R[0], np.zeros((8, 8))) and np.allclose(R[1], np.eye(8))
    A = (1.8 / 3) * (np.eye(8) + np.roll(np.eye(8), 1, 0) + np.roll(np.eye(8), -1, 0))
    B = np.zeros((8, 4))
    B[[0, 2, 4, 6], [0, 1, 2, 3]] = 1
    for k in range(1, 20):
        assert np.abs(R[k + 1] - A @ R[k] - B @ M[k]).max() <= 1e-8


def test_flags_alone_reproduce_the_peers_fully_actuated_ring(tmp_path):
    proc = mesocircuit("compile", "--plant", "ring", "--nodes", 8, "--actuated", "all", "--locality", 2,
                       "--comm-speed", 1, "--horizon", 10, "--fir", "--input-weight", 1, "--json",
                       tmp_path / "r.json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["cost"]["h2"] == pytest.approx(14.3186, abs=1e-4)
    assert report["problem"]["fir"] is True
    assert report["pathways"]["realized"]["forward"] == 8
    assert report["realization"]["max_error"] <= 1e-9


def test_flags_override_the_spec_file(tmp_path):
    proc = mesocircuit("compile", SPEC, "--method", "lqr", "--json", tmp_path / "r.json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["problem"]["method"] == "lqr"
    assert report["cost"]["normalized"] == pytest.approx(1.0)
    assert report["graph"]["blocks"]["DELAY"] == 0


def test_malformed_spec_exits_2_naming_key_and_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[plant]\nkind = "ring"\nnodes = 8\n\n[synthesis]\nhorizon = "twenty"\n')
    proc = mesocircuit("compile", bad, "--json", tmp_path / "r.json")
    assert proc.returncode == 2
    assert "horizon" in proc.stderr and "line 6" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "r.json").exists()


def test_bad_flag_value_exits_2_with_one_message(tmp_path):
    proc = mesocircuit("compile", "--plant", "ring", "--nodes", 8, "--locality", "-1")
    assert proc.returncode == 2
    assert "locality" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("command, flags", [("compile", []), ("compile", ["--locality", 2, "--horizon", 5]),
                                            ("view", ["--out", "v.html"]), ("sweep", ["--vary", "locality=1,2"])])
def test_no_spec_and_no_plant_kind_is_refused_saying_what_to_give(command, flags, tmp_path):
    # before: a default ring ran silently (exit 0), though --help says the plant kind is required
    proc = mesocircuit(command, *flags, "--quiet", cwd=tmp_path)
    assert proc.returncode == 2, proc.stdout
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "no plant given" in proc.stderr and "--plant {ring,chain,grid,graph,matrices}" in proc.stderr
    assert f"mesocircuit {command} paper_ring" in proc.stderr
    assert list(tmp_path.iterdir()) == [] and proc.stdout == ""


def test_infeasible_problem_exits_3_with_cause_and_remedy(tmp_path):
    proc = mesocircuit("compile", SPEC, "--fir", "--json", tmp_path / "r.json", "--svg", tmp_path / "r.svg")
    assert proc.returncode == 3
    assert "uncontrollable" in proc.stderr and "drop fir" in proc.stderr
    assert "cause [uncontrollable_mode]" in proc.stderr and "(checked: feasible)" in proc.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written, not even a temporary file


def test_debug_shows_the_traceback(tmp_path):
    proc = mesocircuit("compile", SPEC, "--fir", "--debug")
    assert proc.returncode != 0 and "Traceback" in proc.stderr


def test_inserted_algebraic_loop_exits_4_naming_its_ports(paper_run, tmp_path):
    _, out = paper_run
    from mesocircuit.graph import BlockKind, EdgeClass, Role
    from mesocircuit.graph.export_json import read_graph_json, write_graph_json

    g = read_graph_json(out / "graph.json")
    builder = g.thaw()
    delta = int(np.flatnonzero((g.role == Role.DELTA) & (g.index == 3))[0])
    xhat = int(np.flatnonzero((g.role == Role.XHAT) & (g.index == 3))[0])
    r1 = builder.add_block(BlockKind.GAIN, 3, role=Role.R_GAIN, value=0.5, index=3, source=3, k=1, lag=0)
    builder.connect(delta, r1, intent=EdgeClass.PREDICTIVE_IFP)
    builder.connect(r1, xhat, intent=EdgeClass.PREDICTIVE_IFP)
    write_graph_json(builder.build(), tmp_path / "edited.json")

    proc = mesocircuit("check", tmp_path / "edited.json")
    assert proc.returncode == 4
    assert "algebraic loop" in proc.stdout and "n3.R(1)[3,3]" in proc.stdout and "n3.dhat" in proc.stdout
    assert mesocircuit("check", out / "graph.json").returncode == 0


def test_node_svg_draws_one_nodes_mesocircuit(tmp_path):
    proc = mesocircuit("compile", SPEC, "--node", 3, "--svg", tmp_path / "node3.svg")
    assert proc.returncode == 0, proc.stderr
    svg = (tmp_path / "node3.svg").read_text()
    assert svg.lstrip().startswith("<?xml") and "cluster_node_3" in svg


def test_node_out_of_range_is_bad_input(tmp_path):
    proc = mesocircuit("compile", SPEC, "--node", 8, "--dot", tmp_path / "x.dot")
    assert proc.returncode == 2 and "0..7" in proc.stderr
    assert not (tmp_path / "x.dot").exists()


def test_same_spec_gives_byte_identical_json_and_dot(paper_run, tmp_path):
    _, out = paper_run
    proc = mesocircuit("compile", SPEC, "--json", tmp_path / "report.json", "--dot", tmp_path / "ring.dot")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "report.json").read_bytes() == (out / "report.json").read_bytes()
    assert (tmp_path / "ring.dot").read_bytes() == (out / "ring.dot").read_bytes()


def test_missing_output_folder_is_refused_before_any_work(tmp_path):
    proc = mesocircuit("compile", SPEC, "--json", tmp_path / "nope" / "r.json")
    assert proc.returncode == 2 and "does not exist" in proc.stderr


def test_equations_of_one_node_are_printed_with_the_solved_gains():
    proc = mesocircuit("compile", SPEC, "--node", 2, "--equations")
    assert proc.returncode == 0, proc.stderr
    lines = {line.split(" = ")[0]: line for line in proc.stdout.splitlines() if " = " in line and "(t)" in line}
    assert lines["dhat_2(t)"] == "dhat_2(t) = x_2(t) - xhat_2(t)"
    # node 2 is actuated (actuator 1) and reads its neighbours' estimates in the same step (latency 0)
    assert "dhat_1(t)" in lines["u_1(t)"] and "dhat_3(t)" in lines["u_1(t)"]
    assert "dhat_2(t-1)" in lines["xhat_2(t)"] and "dhat_2(t)" not in lines["xhat_2(t)"]
