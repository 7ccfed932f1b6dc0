"""`--rfd` as a user runs it: compile (every pass) and sweep work on the final, re-solved design (the plant
with the kept actuators only; codegen: tests/codegen/test_rfd_codegen.py), and rfd with output feedback is
refused."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

# the jittered all-actuated ring, centralized, T = 10: lambda = 100 keeps the actuators at 5 of the 8 nodes
FLAGS = ["--plant", "ring", "--actuated", "all", "--jitter", "0.2", "--seed", "1", "--horizon", "10", "--rfd", "100"]


def mesocircuit(*args):
    return subprocess.run([sys.executable, "-m", "mesocircuit", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def final():
    return synthesize(ring(8, actuated="all", jitter=0.2, seed=1), SynthesisProblem(horizon=10, rfd=100.0))


def test_compile_runs_every_pass_on_the_final_design(tmp_path, final):
    out = tmp_path / "r.json"
    done = mesocircuit("compile", *FLAGS, "--quiet", "--json", out, "--svg", tmp_path / "r.svg")
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    kept = final.rfd.kept_nodes.tolist()
    assert 0 < len(kept) < 8 and report["rfd"]["kept_nodes"] == kept
    assert report["rfd"]["final_h2"] == pytest.approx(report["cost"]["h2"], rel=1e-12)
    assert report["cost"]["h2"] == pytest.approx(final.h2_cost, rel=1e-9)
    assert report["rfd"]["penalized_h2"] > report["rfd"]["unpenalized_h2"]
    # the passes count the final plant: one forward path per kept actuator, allowed and realized
    assert report["pathways"]["allowed"]["forward"] == report["pathways"]["realized"]["forward"] == len(kept)
    assert report["causality"]["ok"] and report["health"]["stable"]
    assert report["realization"]["max_error"] <= 1e-9 * max(1.0, final.h2_cost)
    assert f"keeps {len(kept)} of 8 actuators, at nodes [{', '.join(map(str, kept))}]" in done.stdout
    assert (tmp_path / "r.svg").stat().st_size > 0


def test_sweep_over_rfd_gives_the_actuators_cost_curve(tmp_path):
    out = tmp_path / "s.json"
    done = mesocircuit("sweep", *FLAGS[:-2], "--vary", "rfd=0,300", "--workers", "1", "--json", out)
    assert done.returncode == 0, done.stderr
    rows = json.loads(out.read_text())
    assert [r["rfd"] for r in rows] == [0.0, 300.0]
    assert rows[0]["actuators_kept"] == 8 and rows[1]["actuators_kept"] < 8
    assert rows[1]["forward"] == rows[1]["actuators_kept"] == len(rows[1]["kept_nodes"])
    assert rows[1]["h2"] > rows[0]["h2"] and rows[1]["ratio"] > rows[0]["ratio"]


def test_rfd_with_output_feedback_is_refused_in_one_line(tmp_path):
    done = mesocircuit("compile", *FLAGS, "--feedback", "output", "--quiet")
    assert done.returncode == 2
    assert "rfd chooses actuators for state feedback only" in done.stderr and done.stderr.count("\n") == 1
