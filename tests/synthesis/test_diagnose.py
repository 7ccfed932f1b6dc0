"""Infeasibility diagnosis: each cause is named, and every remedy it proposes really makes the problem
feasible when a user applies it; parameters already at their limit are never proposed."""

import numpy as np
import pytest

from mesocircuit.core.errors import InfeasibleError
from mesocircuit.synthesis import SynthesisProblem, chain, ring, synthesize
from mesocircuit.synthesis.diagnosis import CAUSES
from mesocircuit.synthesis.plant import Plant


def _infeasible(plant, **problem):
    with pytest.raises(InfeasibleError) as info:
        synthesize(plant, SynthesisProblem(**problem))
    exc = info.value
    assert exc.diagnosis is not None and exc.cause == exc.diagnosis.cause
    return exc


def _apply(plant: Plant, problem: SynthesisProblem, remedy):
    """What a user would do with the advice: change that one parameter (or actuate those nodes)."""
    if remedy.parameter == "actuated":
        nodes = sorted(set(plant.actuated_nodes.tolist()) | set(remedy.value))
        build = chain if plant.name.startswith("chain") else ring
        return build(plant.n_nodes, actuated=nodes), problem
    return plant, problem.replace(**{remedy.parameter: remedy.value})


CASES = {
    # FIR on the paper's ring: the odd-node mode (eigenvalue 0.6) is invisible to the actuators
    "uncontrollable_mode": (ring(), dict(locality=2, comm_speed=1, horizon=20, fir=True)),
    # d = 0: a disturbance spreads to the neighbours in one step and only the own actuator may act
    "locality": (ring(), dict(locality=0, comm_speed=1, horizon=20)),
    # a = 1, c = 1: the controller's reach floor(k - 1) stays one hop behind the plant's front k
    "front_unreachable_act_delay": (ring(), dict(locality=2, comm_speed=1, act_delay=1, horizon=20)),
    # c = 1/2 hop per step on a plant that spreads one hop per step
    "front_unreachable_comm_speed": (ring(), dict(locality=2, comm_speed=0.5, horizon=20)),
    # FIR on a chain driven from one end needs T >= 8 steps (its controllability index)
    "horizon": (chain(8, actuated=[0]), dict(horizon=4, fir=True)),
    # s = 1 on the paper's ring: M(1) may not act yet, and the disturbance leaves the 2-hop region
    "sense_delay": (ring(), dict(locality=2, comm_speed=1, horizon=20, sense_delay=1)),
    # FIR in two steps on the even-actuated chain: no horizon or locality helps, actuators do
    "actuator_placement": (chain(8), dict(locality=2, comm_speed=1, horizon=2, fir=True)),
}


@pytest.mark.parametrize("cause", sorted(CASES))
def test_each_cause_is_named_and_every_remedy_it_proposes_works(cause):
    plant, kw = CASES[cause]
    problem = SynthesisProblem(**kw)
    exc = _infeasible(plant, **kw)
    diagnosis = exc.diagnosis
    assert diagnosis.cause == cause and cause in CAUSES
    assert f"[{cause}]" in str(exc)
    assert diagnosis.remedies, "a remedy must be proposed"
    for remedy in diagnosis.remedies:
        assert remedy.label in str(exc)
        p2, q2 = _apply(plant, problem, remedy)
        maps = synthesize(p2, q2)  # raises if the advice was wrong
        if remedy.parameter == "approx_locality":   # feasible by construction: its claim is a stable implemented loop
            assert maps.approx.stable is True
            continue
        assert np.max(maps.feasibility_residual) < 1e-8
    # the relaxations that failed are listed as such, and really fail
    for failed in [r for r in diagnosis.tried if not r.feasible and not r.skipped][:3]:
        p2, q2 = _apply(plant, problem, failed)
        with pytest.raises(InfeasibleError):
            synthesize(p2, q2)


def test_the_smallest_locality_that_works_is_proposed():
    exc = _infeasible(ring(), locality=0, comm_speed=1, horizon=20)
    tried = [r.value for r in exc.diagnosis.tried if r.parameter == "locality"]
    works = [r.value for r in exc.diagnosis.remedies if r.parameter == "locality"]
    assert works == [tried[-1]] and all(v < works[0] for v in tried[:-1])
    assert f"d = {works[0]} (checked: feasible)" in str(exc)


def test_the_front_that_is_never_reached_is_explained_with_the_delays():
    exc = _infeasible(ring(), locality=2, comm_speed=1, act_delay=1, horizon=20)
    text = str(exc)
    assert "no finite locality helps" in text and "a = 1 and c = 1" in text
    assert "a = 0 (checked: feasible)" in text
    # no larger finite d is proposed: each one that was tried failed
    assert all(r.value is None for r in exc.diagnosis.remedies if r.parameter == "locality")


@pytest.mark.parametrize("plant, kw, limit, label", [
    (ring(), dict(horizon=20, fir=True), "locality", "d = "),                        # --locality none
    (ring(), dict(locality=0, horizon=20), "comm_speed", "c = "),                    # --comm-speed inf
    (ring(actuated="all"), dict(locality=0, comm_speed=1, horizon=20), "actuated", "actuators also"),
])
def test_a_parameter_at_its_limit_is_never_proposed(plant, kw, limit, label):
    exc = _infeasible(plant, **kw)
    diagnosis = exc.diagnosis
    assert limit in diagnosis.at_limit
    assert all(r.parameter != limit for r in diagnosis.tried)
    try_line = next(line for line in str(exc).splitlines() if line.strip().startswith("try:"))
    assert label not in try_line


def test_an_unstable_uncontrollable_mode_is_not_hidden_by_a_truncated_horizon():
    """Dropping fir would 'solve' it, but the mode (|lambda| > 1) stays and the loop cannot be stable."""
    exc = _infeasible(ring(actuated=[0]), horizon=20, fir=True)
    assert exc.cause == "unstabilizable_mode"
    assert all(r.parameter != "fir" for r in exc.diagnosis.remedies)
    (remedy,) = exc.diagnosis.remedies
    p2, q2 = _apply(ring(actuated=[0]), SynthesisProblem(horizon=20, fir=True), remedy)
    synthesize(p2, q2)


def test_lqr_on_an_unstabilizable_plant_names_the_mode_and_the_actuators_that_fix_it():
    exc = _infeasible(ring(actuated=[0]), method="lqr")
    assert exc.cause == "unstabilizable_mode"
    (remedy,) = exc.diagnosis.remedies
    p2, q2 = _apply(ring(actuated=[0]), SynthesisProblem(method="lqr"), remedy)
    assert synthesize(p2, q2).K is not None


def test_the_diagnosis_is_json_data():
    import json

    exc = _infeasible(ring(), locality=0, comm_speed=1, horizon=20)
    data = json.loads(json.dumps(exc.diagnosis.to_dict()))
    assert data["cause"] == "locality"
    assert data["remedies"] and all(r["feasible"] for r in data["remedies"])
    assert {r["parameter"] for r in data["tried"]} >= {"locality", "comm_speed"}
    assert data["at_limit"] == ["act_delay", "sense_delay"]
