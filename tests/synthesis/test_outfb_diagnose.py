"""The output-feedback infeasibility diagnosis (synthesis/outfb/diagnose.py) gives compile's verdicts:
every relaxation it lists as "tried without success" is infeasible when compiled, every one it offers
as "checked: feasible" compiles (issue 29: the proximal KKT's stall heuristic called feasible
relaxations failed, while compile solves them with the exact sparse solve)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _budget import budget

from mesocircuit.core.errors import InfeasibleError
from mesocircuit.synthesis import SynthesisProblem, chain, grid, ring
from mesocircuit.synthesis.outfb import diagnose as outfb_diagnose
from mesocircuit.synthesis.outfb.diagnose import relax
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback


def _compiles(plant, problem, meas) -> bool:
    """The compile path's verdict (synthesize_output_feedback, solver "auto"), without diagnosing again."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(outfb_diagnose, "diagnose_output_feedback",
                   lambda *args, **kwargs: InfeasibleError("infeasible (diagnosis skipped)"))
        try:
            synthesize_output_feedback(plant, problem, meas, reference=False)
        except InfeasibleError:
            return False
    return True


def _check_verdicts(plant, problem, meas):
    """Diagnose (when infeasible) and compile every relaxation tried; returns the diagnosis or None."""
    try:
        synthesize_output_feedback(plant, problem, meas, reference=False)
    except InfeasibleError as exc:
        diagnosis = exc.diagnosis
    else:
        return None
    for r in diagnosis.tried:
        assert _compiles(*relax(plant, problem, meas, r.parameter, r.value)) == r.feasible, \
            f"{r.label}: the diagnosis says feasible={r.feasible}, compile says otherwise"
    text = diagnosis.explain()
    for r in diagnosis.remedies:
        assert f"{r.label} (checked: feasible)" in text
    failed = [r.label for r in diagnosis.tried if not r.feasible]
    if failed:
        assert "tried without success: " + "; ".join(failed) in text
    return diagnosis


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "mesocircuit", "compile", *map(str, args)], capture_output=True,
                          text=True, timeout=120)


def test_sense_delayed_chain_offers_the_relaxations_that_compile():
    # before the fix: "tried without success: ... comm speed c = 2; comm speed c = 4; comm speed c = inf;
    # sensing delay s = 0 ..." and "relax several constraints at once", though each compiles alone
    run = _cli("--plant", "chain", "--nodes", 8, "--sense-delay", 1, "--locality", 3, "--comm-speed", 1,
               "--horizon", 12, "--sensed", "0,1,2,4,5,6,7", "--feedback", "output")
    assert run.returncode == 3, run.stderr
    assert "comm speed c = 2 (checked: feasible)" in run.stderr
    assert "sensing delay s = 0 (checked: feasible)" in run.stderr
    assert "relax several constraints at once" not in run.stderr
    failed = next(line for line in run.stderr.splitlines() if "tried without success" in line)
    assert "comm speed" not in failed and "sensing delay" not in failed
    plant = chain(n=8)
    problem = SynthesisProblem(horizon=12, locality=3, comm_speed=1, sense_delay=1, input_weight=1e-6)
    meas = measurement(plant, [0, 1, 2, 4, 5, 6, 7], sigma_v=0.1)
    for change in ({"comm_speed": 2.0}, {"sense_delay": 0}):
        maps = synthesize_output_feedback(plant, problem.replace(**change), meas, reference=False)
        assert np.isfinite(maps.h2_cost)


def test_grid_with_even_sensors_offers_sensing_and_actuating_all():
    # before the fix: "sense more nodes" and "actuators also at ..." were listed as tried without success
    run = _cli("--plant", "grid", "--rows", 3, "--sensed", "even", "--locality", 2, "--comm-speed", 1,
               "--horizon", 10, "--feedback", "output")
    assert run.returncode == 3, run.stderr
    assert "sense more nodes: also at 1, 3, 5, 7 (checked: feasible)" in run.stderr
    assert "actuators also at nodes 1, 3, 5, 7 (checked: feasible)" in run.stderr


def test_every_verdict_of_the_grid_diagnosis_is_the_compile_verdict():
    plant = grid(3)
    problem = SynthesisProblem(horizon=10, locality=2, comm_speed=1, input_weight=1e-6)
    diagnosis = _check_verdicts(plant, problem, measurement(plant, "even", sigma_v=0.1))
    assert diagnosis is not None and diagnosis.remedies


@settings(max_examples=budget(60), suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["chain", "ring"]), n=st.integers(5, 8), missing=st.integers(1, 2),
       seed=st.integers(0, 10_000), locality=st.integers(1, 3), comm_speed=st.sampled_from([0.5, 1.0, 2.0]),
       sense_delay=st.integers(0, 2), act_delay=st.integers(0, 1), horizon=st.integers(5, 10), fir=st.booleans(),
       input_weight=st.sampled_from([1e-6, 1e-2]))
def test_diagnosis_verdicts_are_the_compile_verdicts(kind, n, missing, seed, locality, comm_speed, sense_delay,
                                                     act_delay, horizon, fir, input_weight):
    # R_u = 1e-6 (compile's default) is where the proximal KKT's stall heuristic misjudged feasible problems
    plant = (chain if kind == "chain" else ring)(n=n)
    rng = np.random.default_rng(seed)
    sensed = np.sort(rng.choice(n, n - missing, replace=False))
    problem = SynthesisProblem(horizon=horizon, locality=locality, comm_speed=comm_speed, sense_delay=sense_delay,
                               act_delay=act_delay, fir=fir, input_weight=input_weight)
    _check_verdicts(plant, problem, measurement(plant, sensed.tolist(), sigma_v=0.1))


def test_a_stalled_proximal_kkt_on_a_feasible_problem_is_a_solver_failure_not_infeasible():
    # before: InfeasibleError from the stall heuristic alone, though the exact sparse solve meets every constraint
    from mesocircuit.core.errors import SolverError

    plant = chain(n=7)
    problem = SynthesisProblem(horizon=9, locality=2, comm_speed=1, input_weight=1e-6)
    meas = measurement(plant, [0, 1, 3, 4, 5], sigma_v=0.1)
    assert np.isfinite(synthesize_output_feedback(plant, problem, meas, reference=False).h2_cost)
    with pytest.raises(SolverError, match="use solver 'sparse'"):
        synthesize_output_feedback(plant, problem, meas, solver="kkt", reference=False)
