"""A torus from the command line: `--plant grid --periodic` builds it, and its normalized cost is in the
report JSON, normalized by the exact Fourier LQR reference (equal to the dense DARE's)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from mesocircuit.synthesis import SynthesisProblem, grid
from mesocircuit.synthesis.lqr import lqr_gain
from mesocircuit.synthesis.weights import weight_matrices


def test_periodic_flag_gives_a_torus_whose_normalized_cost_is_in_the_json(tmp_path):
    out = tmp_path / "torus.json"
    proc = subprocess.run([sys.executable, "-m", "mesocircuit.cli", "compile", "--plant", "grid", "--rows", "6",
                           "--cols", "4", "--periodic", "--actuated", "all", "--input-weight", "1",
                           "--locality", "2", "--comm-speed", "1", "--horizon", "20", "--quiet", "--json", out],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    cost = report["cost"]
    assert report["plant"]["name"] == "torus6x4" and report["plant"]["nodes"] == 24
    assert cost["lqr_method"] == "fourier" and "2-D shift (1, 1) of a 6 x 4 lattice" in cost["lqr_note"]
    plant = grid(6, 4, periodic=True, actuated="all")
    Q, Ru = weight_matrices(plant, SynthesisProblem(input_weight=1.0))
    dense = float(np.trace(lqr_gain(plant.dense_A(), plant.dense_B(), Q.toarray(), Ru.toarray())[1]))
    assert cost["lqr"] == pytest.approx(dense, rel=1e-9)
    assert cost["normalized"] == pytest.approx(cost["h2"] / dense, rel=1e-9) and cost["normalized"] > 1
    assert f"normalized {cost['normalized']:.3f}" in proc.stdout


def test_a_torus_too_small_to_wrap_is_refused_at_the_periodic_flag(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mesocircuit.cli", "compile", "--plant", "grid", "--rows", "2",
                           "--cols", "5", "--periodic", "--json", tmp_path / "r.json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "rows, cols >= 3" in proc.stderr and "--periodic" in proc.stderr
    assert not (tmp_path / "r.json").exists()
