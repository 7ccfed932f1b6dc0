"""A newcomer's path (issue 24): an installed user names the shipped examples, asks for the version,
gets a did-you-mean for a mistyped flag, an honest message for --matrices/--edges, progress lines
when the output is not a terminal, and the swing example writes where they stand, not into the package."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def mesocircuit(*args, cwd):
    """`python -m mesocircuit ...` from `cwd` (a folder that is not the repository)."""
    return subprocess.run([sys.executable, "-m", "mesocircuit", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


@pytest.fixture
def elsewhere(tmp_path):
    assert ROOT not in tmp_path.parents and not (tmp_path / "examples").exists()
    return tmp_path


def test_a_shipped_example_compiles_by_name_from_any_folder(elsewhere):
    proc = mesocircuit("compile", "paper_ring", "--quiet", cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("mesocircuit report: ring8 (8 nodes")
    assert proc.stderr == ""  # --quiet: no progress lines either


def test_a_file_that_exists_wins_over_the_example_of_that_name(elsewhere):
    (elsewhere / "paper_ring.toml").write_text('[plant]\nkind = "ring"\nnodes = 6\n[synthesis]\nlocality = 2\n')
    proc = mesocircuit("compile", "paper_ring.toml", "--quiet", cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("mesocircuit report: ring6 (6 nodes")


def test_an_unknown_name_lists_the_shipped_examples(elsewhere):
    proc = mesocircuit("compile", "paper_rng", "--quiet", cwd=elsewhere)
    assert proc.returncode == 2 and "paper_ring, swing_grid" in proc.stderr and proc.stderr.count("\n") == 1


def test_examples_lists_every_shipped_spec_with_a_description(elsewhere):
    from mesocircuit.examples import example_names

    proc = mesocircuit("examples", cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    for name in example_names():
        line = next(ln for ln in proc.stdout.splitlines() if ln.strip().startswith(name[:-5] + " "))
        assert len(line.split(None, 1)[1]) > 20  # a one-line description, not just the name
    path = mesocircuit("examples", "--path", "paper_ring_edges.csv", cwd=elsewhere).stdout.strip()
    assert Path(path).is_file() and Path(path).name == "paper_ring_edges.csv"


def test_version_prints_the_installed_version(elsewhere):
    import importlib.metadata

    import mesocircuit as mc

    try:
        expected = importlib.metadata.version("mesocircuit")
    except importlib.metadata.PackageNotFoundError:
        expected = mc.__version__
    proc = mesocircuit("--version", cwd=elsewhere)
    assert proc.returncode == 0 and proc.stdout.strip() == f"mesocircuit {expected}"


def test_a_mistyped_flag_gets_a_did_you_mean(elsewhere):
    proc = mesocircuit("compile", "paper_ring", "--locallity", "2", cwd=elsewhere)
    assert proc.returncode == 2 and "--locallity (did you mean --locality?)" in proc.stderr


def test_matrices_and_edges_imply_their_plant_kind(elsewhere):
    from mesocircuit.synthesis import chain
    from mesocircuit.io.plant_files import save_plant_npz

    plant = chain(6, spectral_radius=1.2, actuated="all")
    save_plant_npz(elsewhere / "chain6.npz", plant.A, plant.B)
    proc = mesocircuit("compile", "--matrices", "chain6.npz", "--locality", "2", "--horizon", "8", "--quiet",
                       cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("mesocircuit report: chain6 (6 nodes")
    proc = mesocircuit("compile", "--edges", "0-1,1-2,2-3", "--locality", "1", "--horizon", "6", "--quiet",
                       cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("mesocircuit report: graph (4 nodes")


def test_progress_is_one_line_per_stage_on_stderr_off_a_terminal(elsewhere):
    proc = mesocircuit("compile", "paper_ring", cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    stages = [ln for ln in proc.stderr.splitlines() if ln.startswith("mesocircuit: ")]
    assert [ln.split(" done in ")[0] for ln in stages] == [
        "mesocircuit: size check", "mesocircuit: synthesis", "mesocircuit: compile", "mesocircuit: analysis",
        "mesocircuit: health", "mesocircuit: implemented H2"]
    assert all(ln.endswith(" s") for ln in stages)
    assert "mesocircuit:" not in proc.stdout  # stdout stays the report


def test_sweep_prints_a_line_per_point_unless_quiet(elsewhere):
    args = ("sweep", "--plant", "ring", "--nodes", "6", "--horizon", "6", "--vary", "locality=1,2", "--workers", "1")
    loud = mesocircuit(*args, cwd=elsewhere)
    assert loud.returncode == 0, loud.stderr
    points = [ln for ln in loud.stderr.splitlines() if ln.startswith("mesocircuit: sweep: point")]
    assert len(points) == 2 and points[-1].startswith("mesocircuit: sweep: point 2 of 2 done")
    quiet = mesocircuit(*args, "--quiet", cwd=elsewhere)
    assert quiet.returncode == 0 and quiet.stderr == ""


def test_quiet_and_debug_say_what_they_do(elsewhere):
    for command in ("compile", "demo", "ablate", "sweep", "figures"):
        text = " ".join(mesocircuit(command, "--help", cwd=elsewhere).stdout.split())
        assert "--quiet" in text and "no progress output" in text, command
        assert "traceback" in text.lower(), command


def test_the_swing_script_writes_into_the_folder_it_is_given(elsewhere):
    from mesocircuit.examples import example_path

    shipped = example_path("swing_grid.npz")
    before = shipped.stat().st_mtime_ns
    out = elsewhere / "mine"
    proc = subprocess.run([sys.executable, "-m", "mesocircuit.examples.swing_grid", "--out", str(out), "--no-run"],
                          capture_output=True, text=True, cwd=elsewhere, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (out / "swing_grid.npz").is_file() and (out / "swing_grid.toml").is_file()
    assert shipped.stat().st_mtime_ns == before
    here = subprocess.run([sys.executable, "-m", "mesocircuit.examples.swing_grid", "--no-run"],
                          capture_output=True, text=True, cwd=elsewhere, timeout=300)
    assert here.returncode == 0 and (elsewhere / "swing_grid.npz").is_file()
    from mesocircuit.spec import load_spec

    written, original = load_spec(out / "swing_grid.toml").plant, load_spec(example_path("swing_grid")).plant
    assert (written.A != original.A).nnz == 0 and (written.B != original.B).nnz == 0
