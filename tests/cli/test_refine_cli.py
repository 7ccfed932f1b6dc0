"""Controller refinement as a user runs it: `--refine-order` (and a spec's [refine] table) compiles the
refined controller, and every pass, the report's implemented cost and health are that controller's in
closed loop with the plant (two independent computations agree: refinement's own closed loop and the
graph run with the plant); `--maps` keeps the synthesized maps beside the controller's; `compare` shows
both circuits side by side; what refinement cannot start from is refused (exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

REFINE = ["--refine-order", "2", "--refine-locality", "2", "--refine-comm-speed", "1"]


def mesocircuit(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mesocircuit", *map(str, args)], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


def test_compile_reports_the_refined_controller_in_closed_loop(tmp_path):
    out, maps = tmp_path / "r.json", tmp_path / "m.npz"
    done = mesocircuit("compile", "paper_ring", *REFINE, "--quiet", "--json", out, "--maps", maps)
    assert done.returncode == 0, done.stderr
    assert "  refine     controller of order Tc = 2 for the synthesized loop (T = 20" in done.stdout
    report = json.loads(out.read_text())
    ref = report["refine"]
    assert ref["order"] == 2 and ref["target_horizon"] == 20 and ref["objective"] == "l1"
    # the graph with the plant (implemented_h2) and refinement's own loop give one cost, one radius
    assert report["cost"]["implemented_h2"] == pytest.approx(ref["implemented_cost"], rel=1e-8)
    assert report["health"]["spectral_radius"] == pytest.approx(ref["internal_radius"], abs=1e-6)
    assert report["realization"]["max_error"] < 1e-8
    # the circuit is the small one: a fraction of the synthesized controller's memory
    plain = tmp_path / "p.json"
    assert mesocircuit("compile", "paper_ring", "--quiet", "--json", plain).returncode == 0
    assert report["memory"]["total"] * 10 < json.loads(plain.read_text())["memory"]["total"]
    with np.load(maps) as z:
        assert z["R"].shape == (3, 8, 8) and z["M"].shape == (3, 4, 8)
        assert z["R_target"].shape == (21, 8, 8) and z["M_target"].shape == (21, 4, 8)
        assert np.array_equal(z["R"][1], np.eye(8))


def test_a_spec_refine_table_is_the_flags(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('[plant]\nkind = "ring"\n[synthesis]\nlocality = 2\ncomm_speed = 1\n'
                    '[refine]\norder = 2\nlocality = 2\ncomm_speed = 1\n')
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert mesocircuit("compile", spec, "--quiet", "--json", a).returncode == 0
    assert mesocircuit("compile", "paper_ring", *REFINE, "--quiet", "--json", b).returncode == 0
    ra, rb = json.loads(a.read_text())["refine"], json.loads(b.read_text())["refine"]
    assert ra["implemented_cost"] == pytest.approx(rb["implemented_cost"], rel=1e-9)


def test_compare_puts_the_synthesized_and_refined_circuits_side_by_side(tmp_path):
    out = tmp_path / "c.json"
    done = mesocircuit("compare", "paper_ring", *REFINE, "--quiet", "--json", out)
    assert done.returncode == 0, done.stderr
    rows = {r["realization"]: r for r in json.loads(out.read_text())["rows"]}
    plain, refined = rows["patch"], rows["patch, refined Tc=2"]
    assert plain["controller"] == "synthesized" and refined["controller"] == "refined"
    assert refined["memory_cells"] < plain["memory_cells"] and refined["multiply_adds"] < plain["multiply_adds"]
    # a refined row's cost is against the synthesized design's H2: what refinement cost
    assert refined["designed_h2"] == pytest.approx(plain["designed_h2"], rel=1e-12)
    assert 1.0 - 1e-6 < refined["cost_ratio"] < 1.01


@pytest.mark.parametrize("flags, words", [
    (["--refine-order", "2", "--method", "mdesign"], "state-feedback SLS"),
    (["--refine-order", "2", "--feedback", "output"], "state-feedback SLS"),
    (["--refine-objective", "group"], "refine.order"),
    (["--refine-order", "0"], "refine.order"),
])
def test_what_refinement_cannot_take_is_refused(flags, words):
    done = mesocircuit("compile", "paper_ring", "--quiet", *flags)
    assert done.returncode == 2 and words in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
