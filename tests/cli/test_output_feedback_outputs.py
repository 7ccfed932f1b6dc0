"""`compile --feedback output` writes its outputs as a user asks: --json (the report with the four maps'
residuals and the sensor-sharing counts), --dot/--svg of a node's circuit, all or none; `--matrices` with a
plant file holding C measures what C says."""

import json
from pathlib import Path

import numpy as np
import pytest

from mesocircuit.cli import main
from mesocircuit.synthesis import ring
from mesocircuit.synthesis.outfb import measurement
from mesocircuit.io.plant_files import save_plant_npz

SPEC = Path(__file__).resolve().parents[2] / "mesocircuit" / "examples" / "paper_ring.toml"


@pytest.fixture(scope="module")
def even(tmp_path_factory):
    out = tmp_path_factory.mktemp("even")
    rc = main(["compile", str(SPEC), "--feedback", "output", "--sensed", "even", "--locality", "3",
               "--json", str(out / "r.json"), "--dot", str(out / "n3.dot"), "--svg", str(out / "n3.svg"),
               "--node", "3"])
    return rc, out, json.loads((out / "r.json").read_text())


def test_json_report_holds_residuals_pathways_and_sensor_sharing(even):
    rc, _, rep = even
    assert rc == 0
    assert rep["schema"] == "mesocircuit.outfb-report/1" and rep["measurement"]["sensed_nodes"] == [0, 2, 4, 6]
    h2 = rep["cost"]["h2"]
    assert rep["cost"]["normalized"] == pytest.approx(h2 / rep["cost"]["reference"], rel=1e-12)
    res = rep["synthesis"]["residuals"]
    assert sorted(res) == ["R1_identity", "column_NL", "column_RM", "row_ML", "row_RN"]
    assert max(res.values()) <= 1e-8 and rep["synthesis"]["feasibility_residual"] == max(res.values())
    assert sorted(rep["synthesis"]["tails"]) == ["L", "M", "N", "R"]   # truncated: the four tails reported
    paths = rep["pathways"]
    # each y link is one (reader, sensor) read across nodes: with one sensor per even node they are the pairs
    assert paths["links"]["y"] == paths["realized"]["sensor_sharing"] > 0
    assert paths["internal_feedback"] == paths["realized"]["predictive"] + paths["realized"]["communicative"]
    assert paths["ifp_outnumber_forward"] is (paths["internal_feedback"] > paths["realized"]["forward"])
    assert rep["realization"]["max_error"] <= 1e-8 * max(1.0, h2) and rep["causality"]["ok"]
    assert len(rep["memory"]["per_node"]) == 8 and sum(rep["memory"]["per_node"]) == rep["memory"]["cells_total"]


def test_dot_and_svg_draw_the_node_with_beta_and_y_links(even):
    _, out, _ = even
    dot = (out / "n3.dot").read_text()
    assert "Σ β3" in dot and "y1: n2→n3" in dot and "β4: n4→n3" in dot   # the new roles' labels, y links' origin
    assert (out / "n3.svg").read_bytes().lstrip().startswith((b"<?xml", b"<svg"))


def test_plant_file_C_is_the_measurement_and_gives_the_sensed_sets_cost(tmp_path, even, capsys):
    paper = ring()
    path = tmp_path / "ring.npz"
    save_plant_npz(path, paper.A, paper.B, C=measurement(paper, "even").C)
    rc = main(["compile", "--plant", "matrices", "--matrices", str(path), "--feedback", "output", "--horizon", "20",
               "--locality", "3", "--comm-speed", "1", "--input-weight", "1e-6", "--json", str(tmp_path / "f.json")])
    assert rc == 0
    rep = json.loads((tmp_path / "f.json").read_text())
    assert rep["measurement"]["sensed"] == "C" and rep["measurement"]["sensed_nodes"] == [0, 2, 4, 6]
    assert rep["cost"]["h2"] == pytest.approx(even[2]["cost"]["h2"], rel=1e-8)
    capsys.readouterr()
    rc = main(["compile", "--plant", "matrices", "--matrices", str(path), "--feedback", "output", "--sensed", "all"])
    assert rc == 2 and "--sensed and the C in" in capsys.readouterr().err


def test_infeasible_output_feedback_writes_nothing(tmp_path):
    rc = main(["compile", str(SPEC), "--feedback", "output", "--sensed", "even", "--locality", "2",
               "--json", str(tmp_path / "r.json"), "--svg", str(tmp_path / "n.svg")])
    assert rc == 3 and not any(tmp_path.iterdir())
