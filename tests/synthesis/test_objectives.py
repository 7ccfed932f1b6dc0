"""The H-inf and L1 objectives and the mixed H2 + mu L1 (synthesis/objectives.py): each design is optimal for
its own objective, evaluated independently on the maps; every constraint still holds; plain H2 is untouched;
what cannot be solved is refused; the values equal SLSpy's own (SLS_Obj_HInf, SLS_Obj_L1) on its
state_fdbk_example chain, run live from the snapshot or from the numbers benchmarks/store_slspy_objectives.py
stored."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mesocircuit.cli import main
from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import RunSettings, SynthesisProblem, ring, synthesize
from mesocircuit.synthesis.objectives import OBJECTIVES, MONOLITHIC_MAX_UNKNOWNS

ROOT = Path(__file__).resolve().parents[2]
SLSPY = ROOT.parent / "shared" / "peers" / "SLSpy"
if not SLSPY.is_dir():
    SLSPY = Path("/work/shared/peers/SLSpy")
STORED = ROOT / "tests" / "data" / "slspy_objectives.npz"
PAPER = dict(horizon=20, locality=2, comm_speed=1, act_delay=0, fir=False, state_weight=1.0, input_weight=1e-6)


def _independent(maps, first_k=1):
    """H2, the H-inf surrogate and L1 of a design, from its dense maps (numpy only; Q = I, R_u = r I)."""
    R, M = maps.dense_R(), maps.dense_M()
    ru = float(maps.problem.input_weight)
    S = np.hstack([np.vstack([R[k], np.sqrt(ru) * M[k]]) for k in range(first_k, maps.horizon + 1)])
    return float((S ** 2).sum()), float(np.linalg.norm(S, 2)), float(np.abs(S).sum(axis=1).max())


@pytest.fixture(scope="module")
def ring_designs():
    plant = ring()
    designs = {"h2": synthesize(plant, SynthesisProblem(**PAPER))}
    for name, changes in (("hinf", dict(objective="hinf")), ("l1", dict(objective="l1")),
                          ("mixed", dict(l1_weight=0.5))):
        designs[name] = synthesize(plant, SynthesisProblem(**PAPER, **changes))
    return designs


def test_each_design_is_optimal_for_its_own_objective(ring_designs):
    """On the paper's ring each design beats the others on its own objective (computed here from the
    dense maps, not by the package), and pays in H2 for it; the mixed design is optimal for H2 + mu L1."""
    value = {name: _independent(maps) for name, maps in ring_designs.items()}
    h2, hinf, l1 = ({name: v[i] for name, v in value.items()} for i in range(3))
    slack = 1e-7  # the conic solver's accuracy, far above round-off
    assert hinf["hinf"] <= min(hinf.values()) * (1 + slack) and hinf["hinf"] < hinf["h2"] * (1 - 1e-3)
    assert l1["l1"] <= min(l1.values()) * (1 + slack) and l1["l1"] < l1["h2"] * (1 - 1e-2)
    assert h2["h2"] <= min(h2.values()) * (1 + 1e-9) and h2["hinf"] > h2["h2"] and h2["l1"] > h2["h2"]
    mixed = {name: h2[name] + 0.5 * l1[name] for name in value}
    assert mixed["mixed"] <= min(mixed.values()) * (1 + slack) and mixed["mixed"] < mixed["h2"] * (1 - 1e-4)
    # the H2 cost a design reports is its own H2 (not its objective), and only H2 is normalized
    assert ring_designs["hinf"].h2_cost == pytest.approx(h2["hinf"], rel=1e-12)
    assert ring_designs["h2"].normalized_cost is not None
    assert all(ring_designs[name].normalized_cost is None for name in ("hinf", "l1", "mixed"))


def test_the_note_states_the_value_and_the_monolithic_path(ring_designs):
    for name, index in (("hinf", 1), ("l1", 2)):
        maps = ring_designs[name]
        note = maps.notes[0]
        assert note.startswith(f"objective {name} = ") and "cvxpy/Clarabel" in note and "column-wise" in note
        assert float(note.split(" = ")[1].split(":")[0]) == pytest.approx(_independent(maps)[index], rel=1e-5)
        assert maps.solver == "cvxpy-clarabel" and maps.status == "optimal"
    assert "finite-horizon surrogate" in ring_designs["hinf"].notes[0]


def test_every_constraint_holds_under_the_new_objectives():
    """Sensing delay s = 1, actuation delay a = 1 and c = 2 on the ring: the H-inf and L1 designs
    stay on the supports the rule allows (M(1) = 0 and M(2) reads only its own node, by the delays), and meet
    feasibility to round-off."""
    plant = ring(8, actuated="all")
    base = dict(horizon=8, locality=None, comm_speed=2, act_delay=1, sense_delay=1, input_weight=1e-2)
    for objective in ("hinf", "l1"):
        maps = synthesize(plant, SynthesisProblem(**base, objective=objective))
        assert maps.feasibility_residual.max() < 1e-9
        for k in range(maps.horizon + 1):
            outside_R = maps.R[k].toarray()[~maps.support_R(k).toarray()]
            outside_M = maps.M[k].toarray()[~maps.support_M(k).toarray()]
            assert not outside_R.any() and not outside_M.any(), (objective, k)
        assert maps.M[1].count_nonzero() == 0
        rows, cols = maps.M[2].nonzero()
        assert rows.size and np.array_equal(plant.actuator_node[rows], plant.state_node[cols])
        assert maps.R[3].count_nonzero() > plant.n_states   # and the design does use the reach it has


def test_causal_mdesign_counts_M0_in_the_stack():
    plant = ring(6, actuated="all")
    maps = synthesize(plant, SynthesisProblem(method="mdesign", horizon=6, locality=1, comm_speed=1,
                                              input_weight=0.1, objective="hinf"))
    assert maps.M[0].count_nonzero() > 0   # M(0) acts on the sensed disturbance
    value = float(maps.notes[0].split(" = ")[1].split(":")[0])
    assert value == pytest.approx(_independent(maps, first_k=0)[1], rel=1e-5)
    assert "k = 0..T" in maps.notes[0]


def test_h2_stays_the_column_wise_default_and_its_report_unchanged(tmp_path):
    out = {}
    for label, extra in (("default", []), ("explicit", ["--objective", "h2", "--l1-weight", "0"])):
        assert main(["compile", "paper_ring", "--quiet", "--json", str(tmp_path / f"{label}.json"), *extra]) == 0
        out[label] = json.loads((tmp_path / f"{label}.json").read_text())
    for report in out.values():
        del report["synthesis"]["notes"]   # nothing else differs
    assert out["default"] == out["explicit"]
    assert out["default"]["synthesis"]["solver"] == "columnwise" and "objective" not in out["default"]["cost"]


def test_the_report_names_the_objective_and_its_value(tmp_path, capsys):
    path = tmp_path / "r.json"
    assert main(["compile", "paper_ring", "--quiet", "--objective", "l1", "--horizon", "8", "--json", str(path)]) == 0
    printed = capsys.readouterr().out
    report = json.loads(path.read_text())
    cost = report["cost"]
    assert cost["objective"] == "l1" and cost["normalized"] is None and cost["lqr"] is not None
    assert report["synthesis"]["solver"] == "cvxpy-clarabel"
    assert f"L1 {cost['value']:.4f}   H2 {cost['h2']:.4f}" in printed


@pytest.mark.parametrize("problem, settings, words", [
    (dict(method="lqr", objective="hinf"), None, ["method 'sls' or 'mdesign'"]),
    (dict(objective="l1", l1_weight=0.5), None, ["l1_weight", "objective = \"h2\""]),
    (dict(objective="h2", l1_weight=-1.0), None, ["l1_weight", ">= 0"]),
    (dict(objective="hinfinity"), None, ["unknown", "hinf"]),
    (dict(objective="hinf"), RunSettings(solver="columnwise"), ["columnwise", "couples the columns"]),
])
def test_what_cannot_be_solved_is_refused(problem, settings, words):
    with pytest.raises(InputError) as info:
        synthesize(ring(), SynthesisProblem(horizon=5, **problem), settings)
    assert all(w in str(info.value) for w in words), str(info.value)


def test_a_problem_too_large_for_one_conic_solve_is_refused_before_it_is_built():
    n = MONOLITHIC_MAX_UNKNOWNS["hinf"] // 20 + 1   # R(k)[j, j] alone exceed the limit at T = 20
    with pytest.raises(InputError) as info:
        synthesize(ring(n), SynthesisProblem(horizon=20, locality=2, comm_speed=1, objective="hinf"))
    assert "at least" in str(info.value) and "objective \"h2\"" in str(info.value)


def test_cli_refusals_exit_2(capsys):
    assert main(["compile", "paper_ring", "--quiet", "--objective", "hinf", "--solver", "columnwise"]) == 2
    assert "columnwise" in capsys.readouterr().err
    assert main(["compile", "paper_ring", "--quiet", "--objective", "hinf", "--feedback", "output"]) == 2
    assert "output feedback minimizes H2" in capsys.readouterr().err


def test_the_schema_offers_the_objectives_the_solver_knows():
    from mesocircuit.spec import schema

    assert schema.OBJECTIVES == OBJECTIVES and schema.key("synthesis.objective").type.options == OBJECTIVES


# ---------------------------------------------------------------- the peer: SLSpy's own objectives

def _assert_our_values_equal_slspy(path, tmp_path):
    """SLSpy's state_fdbk_example chain (doubly stochastic, rho = 1, alpha = 0.2, every state actuated, FIR,
    C1 = [I; 0], D12 = [0; I], i.e. Q = I, R_u = I) as stored by benchmarks/store_slspy_objectives.py, through
    our command line from a plant file: the H-inf and L1 values equal SLSpy's to 1e-6, centralized and with the
    example's SLS_Cons_dLocalized(act_delay=1, comm_speed=2, d=3) (our locality 2)."""
    stored = np.load(path)
    plant_file = tmp_path / "chain.npz"
    np.savez(plant_file, A=stored["A"], B=stored["B"])
    where = {"centralized": ["--locality", "none", "--comm-speed", "inf"],
             "localized": ["--locality", "2", "--comm-speed", "2", "--act-delay", "1"]}
    for objective in ("hinf", "l1"):
        for name, flags in where.items():
            report = tmp_path / f"{objective}_{name}.json"
            argv = ["compile", "--matrices", str(plant_file), "--horizon", str(int(stored["horizon"])), "--fir",
                    "--input-weight", "1", "--objective", objective, *flags, "--quiet", "--json", str(report)]
            assert main(argv) == 0
            cost = json.loads(report.read_text())["cost"]
            assert cost["value"] == pytest.approx(float(stored[f"slspy_{objective}_{name}"]), rel=1e-6), (objective, name)
    # localization matters for L1 (the stored numbers are not one value four times)
    assert float(stored["slspy_l1_localized"]) > float(stored["slspy_l1_centralized"]) * 1.1


@pytest.mark.slow
@pytest.mark.skipif(not (SLSPY / "slspy").is_dir(), reason="SLSpy snapshot (../shared/peers/SLSpy) is absent")
def test_values_equal_slspy_state_feedback_example(tmp_path):
    """SLSpy's own code, run now from the snapshot (benchmarks/store_slspy_objectives.py), against ours."""
    pytest.importorskip("cvxpy")
    out = tmp_path / "slspy.npz"
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "store_slspy_objectives.py"), "--slspy",
                           str(SLSPY), "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    _assert_our_values_equal_slspy(out, tmp_path)


def test_values_equal_the_stored_slspy_state_feedback_example(tmp_path):
    """The twin for a clone without the snapshot: SLSpy's values stored in tests/data by the same script."""
    _assert_our_values_equal_slspy(STORED, tmp_path)
