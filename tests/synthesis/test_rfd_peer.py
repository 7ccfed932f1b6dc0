"""RFD against the peer: SLSpy's state_fdbk_rfd_example (10-state random chain, rho = 0.8, seed 0, FIR 15),
run by SLSpy's own code (benchmarks/store_slspy_rfd.py, Clarabel for its GUROBI), and the same plant through
our command line with --rfd-variant m1 (SLSpy's rule for the kept actuators): the penalized optimum, the
kept actuators and the re-solved H2 equal. Live when the snapshot is there; a twin on the stored numbers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
STORED = ROOT / "tests" / "data" / "slspy_rfd_example.npz"
SLSPY = ROOT.parent / "shared" / "peers" / "SLSpy"
if not SLSPY.is_dir():
    SLSPY = Path("/work/shared/peers/SLSpy")
# SLSpy's SLS_Cons_dLocalized(act_delay = 1, comm_speed = 2, d = 3): its d counts the node itself
LOCAL = ["--locality", "2", "--comm-speed", "2", "--act-delay", "1"]
_RUNS: dict = {}   # one CLI run per (plant, case, lambda): the live test, its twin and the rule check share it


def _ours(tmp_path: Path, A, B, case: str, lam: float) -> dict:
    key = (np.asarray(A).tobytes(), np.asarray(B).tobytes(), case, lam)
    if key not in _RUNS:
        _RUNS[key] = _run_cli(tmp_path, A, B, case, lam)
    return _RUNS[key]


def _run_cli(tmp_path: Path, A, B, case: str, lam: float) -> dict:
    plant = tmp_path / "chain.npz"
    np.savez(plant, A=A, B=B)
    out = tmp_path / f"{case}-{lam:g}.json"
    cmd = [sys.executable, "-m", "mesocircuit", "compile", "--matrices", str(plant), "--horizon", "15", "--fir",
           "--input-weight", "1", "--rfd", repr(lam), "--rfd-variant", "m1", "--quiet", "--json", str(out)]
    cmd += LOCAL if case == "local" else []
    done = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(out.read_text())


def _assert_ours_equal_slspy(path: Path, tmp_path: Path, row: int) -> None:
    stored = np.load(path)
    case, lam = str(stored["case"][row]), float(stored["lam"][row])
    report = _ours(tmp_path, stored["A"], stored["B"], case, lam)["rfd"]
    assert report["variant"] == "m1" and report["converged"]
    assert report["kept"] == np.flatnonzero(stored["kept"][row]).tolist()
    assert report["objective"] == pytest.approx(float(stored["penalized"][row]), rel=1e-6)
    assert report["final_h2"] == pytest.approx(float(stored["final"][row]), rel=1e-6)


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    if not (SLSPY / "slspy").is_dir():
        pytest.skip("SLSpy snapshot (../shared/peers/SLSpy) is absent")
    pytest.importorskip("cvxpy")
    out = tmp_path_factory.mktemp("slspy") / "rfd.npz"
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "store_slspy_rfd.py"), "--slspy", str(SLSPY),
                           "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("row", [0, 2])   # centralized lambda = 10 (3 kept), localized lambda = 1 (8 kept)
def test_rfd_equals_slspy_state_fdbk_rfd_example(live, tmp_path, row):
    """SLSpy's own code, run now from the snapshot, against our CLI."""
    _assert_ours_equal_slspy(live, tmp_path, row)


@pytest.mark.parametrize("row", [0, 1, 2])
def test_rfd_equals_the_stored_slspy_results(tmp_path, row):
    """The twin for a clone without the snapshot: SLSpy's numbers stored in tests/data by the same script."""
    _assert_ours_equal_slspy(STORED, tmp_path, row)


def test_slspy_m1_rule_drops_actuators_the_optimum_still_uses(tmp_path):
    """The documented difference (synthesis/rfd.py): at the centralized lambda = 10 SLSpy's rule (row of
    M(1) above 1e-4) keeps fewer actuators than the rows of M over every k say are in use at the optimum."""
    stored = np.load(STORED)
    report = _ours(tmp_path, stored["A"], stored["B"], "central", 10.0)["rfd"]
    norms = np.array(report["row_norms"])
    in_use = np.flatnonzero(norms > 1e-4 * norms.max())
    assert set(report["kept"]) < set(in_use.tolist())
