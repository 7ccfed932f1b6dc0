"""RFD combined with what users asked the peers for, through the exact cvxpy path: the H-inf and L1 objectives
and approximate localization (robust SLS under a locality), against SLSpy's own code (SLS_Obj_RFD added to
SLS_Obj_HInf / SLS_Obj_L1, or to SLS_Obj_H2 with SLS_Cons_ApproxdLocalized) on its RFD example plant
(benchmarks/store_slspy_rfd_combos.py, live from the snapshot, and a twin on the numbers it stored): the penalized
optimum, SLSpy's kept actuators (--rfd-variant m1) and the re-solved optimum equal to 1e-6."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import RunSettings, SynthesisProblem, ring, synthesize

ROOT = Path(__file__).resolve().parents[2]
STORED = ROOT / "tests" / "data" / "slspy_rfd_combos.npz"
SLSPY = ROOT.parent / "shared" / "peers" / "SLSpy"
if not SLSPY.is_dir():
    SLSPY = Path("/work/shared/peers/SLSpy")


def _ours(tmp_path: Path, stored, row: int) -> dict:
    plant = tmp_path / "chain.npz"
    np.savez(plant, A=stored["A"], B=stored["B"])
    objective, lam = str(stored["objective"][row]), float(stored["lam"][row])
    out = tmp_path / f"{objective}.json"
    cmd = [sys.executable, "-m", "mesocircuit", "compile", "--matrices", str(plant), "--horizon",
           str(int(stored["horizon"])), "--state-weight", "1", "--input-weight", "1", "--rfd", repr(lam),
           "--rfd-variant", "m1", "--quiet", "--json", str(out)]
    if objective == "approx":   # SLSpy's d = 3 is our locality 2; its Delta(T) is bounded: truncated
        cmd += ["--no-fir", "--locality", "2", "--comm-speed", "2", "--act-delay", "1",
                "--approx-locality", repr(float(stored["rob_coeff"]))]
    else:
        cmd += ["--fir", "--objective", objective]
    done = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(out.read_text())["rfd"]


def _assert_ours_equal_slspy(path: Path, tmp_path: Path) -> None:
    stored = np.load(path)
    for row in range(stored["lam"].size):
        report = _ours(tmp_path, stored, row)
        assert report["solver"] == "cvxpy-clarabel" and report["variant"] == "m1"
        assert report["kept"] == np.flatnonzero(stored["kept"][row]).tolist()
        assert 0 < len(report["kept"]) < stored["B"].shape[1] or str(stored["objective"][row]) == "l1"
        assert report["objective"] == pytest.approx(float(stored["penalized"][row]), rel=1e-6)
        assert report["final_value"] == pytest.approx(float(stored["final"][row]), rel=1e-6)


@pytest.mark.slow
def test_rfd_combinations_equal_slspy_run_now(tmp_path):
    """SLSpy's own code, run now from the snapshot, against our CLI."""
    if not (SLSPY / "slspy").is_dir():
        pytest.skip("SLSpy snapshot (../shared/peers/SLSpy) is absent")
    pytest.importorskip("cvxpy")
    out = tmp_path / "combos.npz"
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "store_slspy_rfd_combos.py"), "--slspy",
                           str(SLSPY), "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    _assert_ours_equal_slspy(out, tmp_path)


def test_rfd_combinations_equal_the_stored_slspy_results(tmp_path):
    """The twin for a clone without the snapshot: SLSpy's numbers stored in tests/data by the same script."""
    _assert_ours_equal_slspy(STORED, tmp_path)


def test_rfd_with_hinf_equals_an_independent_cvxpy_formulation():
    """The penalized stage written here from its definition (full matrices, no column assembly): sigma_max of
    [R(k); R_u^1/2 M(k)] side by side over k = 1..T plus lambda * sum_p ||row p of M over every k||."""
    import cvxpy as cp

    plant = ring(5, actuated="all", jitter=0.3, seed=4)
    T, lam, ru = 5, 0.5, 0.5
    A, B = plant.dense_A(), plant.dense_B()
    n, m = B.shape
    R = [cp.Variable((n, n)) for _ in range(T + 1)]
    M = [cp.Variable((m, n)) for _ in range(T + 1)]
    cons = [R[1] == np.eye(n)] + [R[k + 1] == A @ R[k] + B @ M[k] for k in range(1, T)]
    S = cp.hstack([cp.vstack([R[k], np.sqrt(ru) * M[k]]) for k in range(1, T + 1)])
    penalty = sum(cp.norm(cp.hstack([M[k][p, :] for k in range(1, T + 1)]), 2) for p in range(m))
    ref = cp.Problem(cp.Minimize(cp.sigma_max(S) + lam * penalty), cons)
    ref.solve(solver=cp.CLARABEL)
    ours = synthesize(plant, SynthesisProblem(horizon=T, objective="hinf", input_weight=ru, rfd=lam),
                      RunSettings(quiet=True)).rfd
    assert ours.objective == pytest.approx(ref.value, rel=1e-6)
    assert ours.objective_name == "hinf" and ours.penalized_value < ours.objective


def test_the_columnwise_solver_is_refused_for_a_coupled_rfd():
    plant = ring(5, actuated="all", jitter=0.3, seed=4)
    with pytest.raises(InputError, match="solved as one cvxpy/Clarabel problem"):
        synthesize(plant, SynthesisProblem(horizon=4, objective="l1", rfd=0.5), RunSettings(solver="columnwise"))
    with pytest.raises(InputError, match="solved as one cvxpy/Clarabel problem"):
        synthesize(plant, SynthesisProblem(horizon=4, robust=10.0, rfd=0.5), RunSettings(solver="columnwise"))
