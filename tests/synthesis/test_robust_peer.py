"""Robust SLS (`robust`, SLSpy's SLS_Cons_Robust) against the peer: SLSpy's own code on an unstable 8-state chain
it generates (benchmarks/store_slspy_robust.py, run live from the snapshot, or the numbers it stored in tests/data),
and the same plant through our command line: objective H2 + robust * gamma and gamma equal to 1e-6. And the claim
the implementation rests on: `robust` and `approx_locality` are one problem (SLSpy's SLS_Cons_ApproxdLocalized is
SLS_Cons_Robust plus SLS_Cons_dLocalized), the one with, the other without, the problem's locality."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import RunSettings, SynthesisProblem, chain, synthesize

ROOT = Path(__file__).resolve().parents[2]
SLSPY = ROOT.parent / "shared" / "peers" / "SLSpy"
if not SLSPY.is_dir():
    SLSPY = Path("/work/shared/peers/SLSpy")
STORED = ROOT / "tests" / "data" / "slspy_robust_example.npz"


def _assert_cli_equals_slspy(stored_path: Path, tmp_path: Path) -> None:
    """SLSpy: Q = R_u = I, no locality, Delta(T) = -(A R(T) + B M(T)) bounded (our truncated design)."""
    stored = np.load(stored_path)
    plant_file = tmp_path / "slspy_chain.npz"
    np.savez(plant_file, A=stored["A"], B=stored["B"])
    for row, coeff in enumerate(stored["coeff"]):
        report = tmp_path / f"r{row}.json"
        argv = [sys.executable, "-m", "mesocircuit", "compile", "--plant", "matrices", "--matrices", str(plant_file),
                "--horizon", str(int(stored["horizon"])), "--state-weight", "1", "--input-weight", "1", "--no-fir",
                "--robust", repr(float(coeff)), "--quiet", "--json", str(report)]
        done = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path)
        assert done.returncode == 0, done.stderr[-2000:]
        out = json.loads(report.read_text())
        ours = out["approx"]
        assert ours["form"] == "robust SLS" and out["problem"]["robust"] == float(coeff)
        assert ours["objective"] == pytest.approx(float(stored["slspy_objective"][row]), rel=1e-6)
        assert ours["gamma"] == pytest.approx(float(stored["slspy_gamma"][row]), rel=1e-6, abs=1e-6)
        assert ours["delta_norm"] == pytest.approx(ours["gamma"], rel=1e-6, abs=1e-6)


@pytest.mark.slow
@pytest.mark.skipif(not (SLSPY / "slspy").is_dir(), reason="SLSpy snapshot (../shared/peers/SLSpy) is absent")
def test_cli_equals_slspy_robust_sls(tmp_path):
    """SLSpy's own code, run now from the snapshot, against our CLI."""
    pytest.importorskip("cvxpy")
    out = tmp_path / "slspy.npz"
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "store_slspy_robust.py"), "--slspy", str(SLSPY),
                           "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["gamma"][0] > 0.1   # the recursion is relaxed
    _assert_cli_equals_slspy(out, tmp_path)


def test_cli_equals_the_stored_slspy_robust_sls(tmp_path):
    """The twin for a clone without the snapshot: the plant and SLSpy's numbers stored by the same script."""
    _assert_cli_equals_slspy(STORED, tmp_path)


@pytest.mark.parametrize("locality", [None, 1])
def test_robust_and_approx_locality_are_one_problem(locality):
    """robust = c is approx_locality = c: without a locality SLSpy's SLS_Cons_Robust, with one its
    SLS_Cons_ApproxdLocalized; the same maps bit for bit, the report naming which form it is."""
    plant = chain(6, spectral_radius=1.3, actuated="even", seed=1)
    base = dict(horizon=6, locality=locality, comm_speed=None if locality is None else 1, input_weight=1.0)
    a = synthesize(plant, SynthesisProblem(robust=10.0, **base), RunSettings(quiet=True))
    b = synthesize(plant, SynthesisProblem(approx_locality=10.0, **base), RunSettings(quiet=True))
    assert all((x != y).nnz == 0 for x, y in zip(a.R + a.M, b.R + b.M))
    assert a.approx.objective == b.approx.objective and a.approx.gamma > 0
    assert a.approx.form == ("robust SLS" if locality is None else "approximate localization")


@pytest.mark.parametrize("changes, says", [
    (dict(robust=10.0, approx_locality=20.0), "set one coefficient"),
    (dict(robust=-1.0), "robust (the coefficient of gamma"),
    (dict(robust=float("nan")), "must be a finite number > 0"),
    (dict(robust=10.0, method="mdesign"), "method \"sls\""),
])
def test_bad_robust_values_are_refused(changes, says):
    with pytest.raises(InputError) as info:
        SynthesisProblem(**changes)
    assert says in str(info.value)


def test_the_same_value_twice_is_one_coefficient():
    assert SynthesisProblem(robust=10.0, approx_locality=10.0).approx_locality == 10.0
