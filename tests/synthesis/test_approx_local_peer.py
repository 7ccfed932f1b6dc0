"""Approximate localization against the peer: SLSpy's own SLS_Cons_ApproxdLocalized on its state_fdbk_example
plant (run live from the snapshot by benchmarks/store_slspy_approx.py, or the numbers that script stored in
tests/data), and the same plant through our command line as a .npz plant file: objective H2 + rob_coeff gamma
and gamma equal to 1e-6 relative."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SLSPY = ROOT.parent / "shared" / "peers" / "SLSpy"
if not SLSPY.is_dir():
    SLSPY = Path("/work/shared/peers/SLSpy")
STORED = ROOT / "tests" / "data" / "slspy_approx_localized_example.npz"


def _assert_cli_equals_slspy(stored_path: Path, tmp_path: Path) -> None:
    """SLSpy's d counts d + 1 (DESIGN.md section 3): its d = 3 is our --locality 2; act_delay and comm_speed
    are the same numbers; Q = R_u = I; its Delta(T) is bounded, not zero: our truncated design."""
    stored = np.load(stored_path)
    plant_file = tmp_path / "slspy_chain.npz"
    np.savez(plant_file, A=stored["A"], B=stored["B"])
    report = tmp_path / "r.json"
    argv = [sys.executable, "-m", "mesocircuit", "compile", "--plant", "matrices", "--matrices", str(plant_file),
            "--horizon", str(int(stored["horizon"])), "--locality", str(int(stored["slspy_d"]) - 1),
            "--comm-speed", str(float(stored["comm_speed"])), "--act-delay", str(int(stored["act_delay"])),
            "--state-weight", "1", "--input-weight", "1", "--no-fir",
            "--approx-locality", str(float(stored["rob_coeff"])), "--quiet", "--json", str(report)]
    done = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    ours = json.loads(report.read_text())["approx"]
    assert ours["objective"] == pytest.approx(float(stored["slspy_objective"]), rel=1e-6)
    assert ours["gamma"] == pytest.approx(float(stored["slspy_gamma"]), rel=1e-6)
    assert ours["delta_norm"] == pytest.approx(ours["gamma"], rel=1e-6)   # the maps carry the Delta gamma bounds


@pytest.mark.slow
@pytest.mark.skipif(not (SLSPY / "slspy").is_dir(), reason="SLSpy snapshot (../shared/peers/SLSpy) is absent")
def test_cli_equals_slspy_approx_localized_example(tmp_path):
    """SLSpy's own code, run now from the snapshot (benchmarks/store_slspy_approx.py), against our CLI."""
    pytest.importorskip("cvxpy")
    out = tmp_path / "slspy.npz"
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "store_slspy_approx.py"), "--slspy", str(SLSPY),
                           "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["gamma"] > 0   # the exact locality is violated
    _assert_cli_equals_slspy(out, tmp_path)


def test_cli_equals_the_stored_slspy_approx_localized_example(tmp_path):
    """The twin for a clone without the snapshot: the plant and SLSpy's numbers stored in tests/data by the
    same script."""
    _assert_cli_equals_slspy(STORED, tmp_path)
