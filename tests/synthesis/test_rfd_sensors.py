"""Sensor selection under output feedback (`rfd_sensors`, synthesis/outfb/sensors.py): the penalized stage equals an
independent dense cvxpy formulation written here from DESIGN.md section 9 (no assembly code shared), the kept
sensors are the groups that survive, the design is re-solved with them only, the command line reports them in
rfd.kept_sensors, and state feedback refuses the key. (SLSpy's RFD chooses actuators only: no peer to run.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

T, SIGMA_V, LAM = 6, 0.5, 3.0


def _plant():
    return ring(6, actuated="all", jitter=0.3, seed=2, spectral_radius=0.9)


def _reference(plant, meas, lam):
    """min sigma_w^2 (||R||^2 + ||M||^2) + sigma_v^2 (||N||^2 + ||L||^2) + lam sum_q ||(N(k)[:, q], L(k)[:, q])_k||
    subject to section 9's feasibility (no locality: full supports; Q = I, R_u = 1)."""
    import cvxpy as cp

    A, B, C = plant.dense_A(), plant.dense_B(), meas.C.toarray()
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    R = [np.zeros((n, n))] + [cp.Variable((n, n)) for _ in range(T)]
    N = [np.zeros((n, p))] + [cp.Variable((n, p)) for _ in range(T)]
    M = [np.zeros((m, n))] + [cp.Variable((m, n)) for _ in range(T)]
    L = [cp.Variable((m, p)) for _ in range(T + 1)]
    cons = [R[1] == np.eye(n), N[1] == B @ L[0], M[1] == L[0] @ C]
    for k in range(1, T):
        cons += [R[k + 1] == A @ R[k] + B @ M[k], N[k + 1] == A @ N[k] + B @ L[k],
                 R[k + 1] == R[k] @ A + N[k] @ C, M[k + 1] == M[k] @ A + L[k] @ C]
    cost = sum(cp.sum_squares(R[k]) + cp.sum_squares(M[k]) for k in range(1, T + 1))
    cost += SIGMA_V ** 2 * (sum(cp.sum_squares(N[k]) for k in range(1, T + 1))
                            + sum(cp.sum_squares(L[k]) for k in range(T + 1)))
    groups = [cp.hstack([N[k][:, q] for k in range(1, T + 1)] + [L[k][:, q] for k in range(T + 1)]) for q in range(p)]
    prob = cp.Problem(cp.Minimize(cost + lam * sum(cp.norm(g, 2) for g in groups)), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob.value, np.array([float(np.linalg.norm(g.value)) for g in groups])


@pytest.fixture(scope="module")
def chosen():
    plant = _plant()
    meas = measurement(plant, "all", sigma_v=SIGMA_V)
    problem = SynthesisProblem(horizon=T, input_weight=1.0, rfd_sensors=LAM)
    return plant, meas, problem, synthesize_output_feedback(plant, problem, meas)


def test_the_penalized_stage_equals_an_independent_cvxpy_formulation(chosen):
    plant, meas, _, maps = chosen
    value, norms = _reference(plant, meas, LAM)
    record = maps.rfd
    assert record.objective == pytest.approx(value, rel=1e-6)
    assert np.abs(record.group_norms - norms).max() <= 1e-5 * norms.max()
    assert record.kept_sensors.tolist() == np.flatnonzero(norms > 1e-4 * norms.max()).tolist()


def test_the_design_is_re_solved_with_the_kept_sensors_only(chosen):
    plant, meas, problem, maps = chosen
    kept = maps.rfd.kept_sensors
    assert 0 < kept.size < meas.n_sensors and maps.measurement.n_sensors == kept.size
    alone = synthesize_output_feedback(plant, problem.replace(rfd_sensors=None),
                                       meas.replace(C=meas.C[kept], sensor_node=meas.sensor_node[kept]))
    assert maps.h2_cost == pytest.approx(alone.h2_cost, rel=1e-10) == maps.rfd.final_h2
    assert maps.rfd.final_h2 >= maps.rfd.unpenalized_h2 * (1 - 1e-9)


def test_the_command_line_reports_the_kept_sensors(tmp_path):
    out = tmp_path / "r.json"
    cmd = [sys.executable, "-m", "mesocircuit", "compile", "--plant", "ring", "--nodes", "6", "--actuated", "all",
           "--jitter", "0.3", "--seed", "2", "--spectral-radius", "0.9", "--horizon", str(T), "--input-weight", "1",
           "--feedback", "output", "--measurement-noise", str(SIGMA_V), "--rfd-sensors", str(LAM), "--quiet",
           "--json", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads(out.read_text())
    assert report["rfd"]["kept_sensors"] == [4, 5] and report["rfd"]["sensors_lambda"] == LAM


def test_state_feedback_and_bad_values_are_refused():
    with pytest.raises(InputError, match="rfd_sensors chooses sensors under output feedback"):
        synthesize(_plant(), SynthesisProblem(horizon=4, rfd_sensors=1.0))
    with pytest.raises(InputError, match="rfd_sensors must be a finite number"):
        SynthesisProblem(rfd_sensors=-1.0)
    plant = _plant()
    with pytest.raises(InputError, match="drops every sensor"):
        synthesize_output_feedback(plant, SynthesisProblem(horizon=T, input_weight=1.0, rfd_sensors=100.0),
                                   measurement(plant, "all", sigma_v=SIGMA_V))
