"""The IOP from the command line, as a user runs it: `compile --feedback output --parametrization iop` on an
open-loop stable plant (the report, its JSON, the maps file, the graph file that `check` reads back), and the
refusals a user can act on (an unstable plant, the key without output feedback); `view` and `codegen` of it."""

import json
import subprocess
import sys

import numpy as np

STABLE = ["--plant", "chain", "--nodes", "5", "--spectral-radius", "0.5", "--horizon", "12", "--input-weight", "1",
          "--feedback", "output", "--parametrization", "iop", "--quiet"]


def _run(args, cwd):
    return subprocess.run([sys.executable, "-m", "mesocircuit", *args], capture_output=True, text=True, cwd=cwd)


def test_compile_iop_reports_the_circuit_and_writes_its_files(tmp_path):
    done = _run(["compile", *STABLE, "--json", "r.json", "--maps", "m.npz", "--graph-json", "g.json"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "IOP output-feedback controller" in done.stdout and "internally stable" in done.stdout
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["schema"] == "mesocircuit.iop-report/1" and report["problem"]["parametrization"] == "iop"
    assert abs(report["plant"]["open_loop_radius"] - 0.5) < 1e-12 and report["problem"]["taps"] == 5
    assert report["causality"]["ok"] and report["edges"]["mismatch"] == 0 and report["health"]["stable"]
    assert report["realization"]["max_error"] < report["synthesis"]["plant_tail"]   # only the dropped taps differ
    assert report["pathways"]["realized"]["forward"] == 3
    maps = np.load(tmp_path / "m.npz")
    assert {"X", "W", "Y", "Z", "G", "C"} <= set(maps.files) and np.allclose(maps["X"][0], np.eye(5))
    check = _run(["check", "g.json"], tmp_path)
    assert check.returncode == 0 and "IOP output feedback" in check.stdout
    assert f"communicative IFP {report['pathways']['realized']['communicative']}" in check.stdout


def test_an_unstable_plant_is_refused_naming_its_radius(tmp_path):
    done = _run(["compile", "--plant", "ring", "--horizon", "8", "--feedback", "output", "--parametrization", "iop",
                 "--quiet"], tmp_path)
    assert done.returncode == 2
    assert "open-loop stable" in done.stderr and "1.8" in done.stderr and 'parametrization "sls"' in done.stderr


def test_parametrization_without_output_feedback_is_refused(tmp_path):
    done = _run(["compile", "--plant", "ring", "--horizon", "8", "--parametrization", "iop", "--quiet"], tmp_path)
    assert done.returncode == 2 and "synthesis.parametrization" in done.stderr and "--feedback output" in done.stderr


def test_codegen_writes_the_iop_circuit_and_its_harness_builds_and_runs(tmp_path):
    done = _run(["codegen", *STABLE, "--out", "cg"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "cg" / "node_0.c").is_file() and (tmp_path / "cg" / "Makefile").is_file()
    assert subprocess.run(["make", "-s", "-C", str(tmp_path / "cg")], capture_output=True).returncode == 0
    ran = subprocess.run([str(tmp_path / "cg" / "closed_loop"), "2", "12"], capture_output=True, text=True)
    assert ran.returncode == 0 and len(ran.stdout.splitlines()) == 13


def test_view_writes_the_iop_page(tmp_path):
    done = _run(["view", *STABLE, "--out", "v.html"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    page = (tmp_path / "v.html").read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and '"method":"iop-output-feedback"' in page


def test_the_python_run_gives_the_iop_report_and_a_notebook_table():
    from mesocircuit.pipeline import run
    from mesocircuit.spec.build import spec_from_options

    result = run(spec_from_options(kind="chain", nodes=5, spectral_radius=0.5, horizon=12, input_weight=1.0,
                                   feedback="output", parametrization="iop", quiet=True))
    assert result.report["schema"] == "mesocircuit.iop-report/1" and result.health.stable is True
    assert "iop-output-feedback" in repr(result) and "predictive IFP (Z on u)" in result._repr_html_()
