"""Approximate localization (synthesis/approx_local.py): the paper's ring at d = 1, infeasible exactly, gets a
controller whose gamma, Delta and implemented loop are reported; the problem equals an independent cvxpy
statement of SLSpy's constraints; the compiled graph runs at the rate the health pass reports; the
diagnosis proposes it only when checked stable; bad values and too-large problems are refused."""

import subprocess
import sys

import numpy as np
import pytest

from mesocircuit.analysis import check_realization
from mesocircuit.analysis.health import implementation_health, numerical_health
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InfeasibleError, InputError
from mesocircuit.graph.execute import lower, run_steps
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize
from mesocircuit.synthesis import approx_local

D1 = dict(locality=1, comm_speed=1, horizon=20)


@pytest.fixture(scope="module")
def ring_d1():
    """rob_coeff 100 (the first the diagnosis tries) and 1 (too cheap a Delta: the implemented loop is unstable)."""
    return {rob: synthesize(ring(), SynthesisProblem(**D1, approx_locality=rob)) for rob in (100.0, 1.0)}


def test_the_paper_ring_at_d1_is_infeasible_exactly_but_gets_an_approximately_local_controller(ring_d1):
    with pytest.raises(InfeasibleError):
        synthesize(ring(), SynthesisProblem(**D1))
    maps = ring_d1[100.0]
    a = maps.approx
    assert a.gamma > 0.1                                   # the locality is violated, by a measured amount
    assert a.delta_norm == pytest.approx(a.gamma, rel=1e-6)  # the maps carry the Delta that gamma bounds
    assert a.objective == pytest.approx(maps.h2_cost + 100.0 * a.delta_norm, rel=1e-12)
    # the locality itself is hard: R(k), M(k) stay on the d = 1 support
    for k in range(maps.horizon + 1):
        assert not np.any((maps.R[k].toarray() != 0) & ~maps.support_R(k).toarray())
        assert not np.any((maps.M[k].toarray() != 0) & ~maps.support_M(k).toarray())
    assert a.stable is True and a.loop_radius < 1
    assert any("gamma =" in note for note in maps.notes)


def _delta(plant, R, M):
    return np.hstack([d.toarray() for d in approx_local.delta_elements(plant, R, M)])


def test_the_solve_equals_an_independent_cvxpy_statement_of_slspys_constraints():
    """SLSpy's SLS_Cons_ApproxdLocalized written out on full matrices with support masks (not our column
    assembly): the same objective and gamma to 1e-6."""
    cp = pytest.importorskip("cvxpy")
    plant, T, rob = ring(), 8, 30.0
    problem = SynthesisProblem(locality=1, comm_speed=1, horizon=T, input_weight=1.0, approx_locality=rob)
    ours = synthesize(plant, problem)
    A, B = plant.dense_A(), plant.dense_B()
    n, m = B.shape
    hop = np.abs(np.arange(n)[:, None] - np.arange(n)[None, :])
    hop = np.minimum(hop, n - hop)
    act = plant.actuator_node
    R = [cp.Variable((n, n)) for _ in range(T + 1)]
    M = [cp.Variable((m, n)) for _ in range(T + 1)]
    Delta = [cp.Variable((n, n)) for _ in range(T + 1)]
    gamma = cp.Variable()
    cons = [R[0] == 0, M[0] == 0, R[1] - Delta[0] == np.eye(n), -Delta[T] == A @ R[T] + B @ M[T],
            cp.norm(cp.bmat([Delta]), "inf") <= gamma]
    cons += [R[k + 1] - Delta[k] == A @ R[k] + B @ M[k] for k in range(1, T)]
    for k in range(1, T + 1):
        r = min(1, k)
        cons += [cp.multiply(R[k], (hop > r).astype(float)) == 0, cp.multiply(M[k], (hop[act] > r).astype(float)) == 0]
    h2 = sum(cp.sum_squares(R[k]) + cp.sum_squares(M[k]) for k in range(T + 1))
    ref = cp.Problem(cp.Minimize(h2 + rob * gamma), cons)
    ref.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert ours.approx.objective == pytest.approx(ref.value, rel=1e-6)
    assert ours.approx.gamma == pytest.approx(float(gamma.value), rel=1e-6)
    assert ours.approx.gamma > 0


def test_the_compiled_graph_runs_at_the_rate_health_reports(ring_d1):
    """Executed in closed loop with the plant, an impulse decays (rob_coeff 100) or grows (rob_coeff 1) at the
    spectral radius of the Delta loop, which health computes from the compiled gains."""
    for rob, maps in ring_d1.items():
        compiled = compile_maps(maps)
        health = numerical_health(compiled.graph)
        assert health.spectral_radius == pytest.approx(maps.approx.loop_radius, rel=1e-8)
        assert implementation_health(maps).spectral_radius == pytest.approx(health.spectral_radius, rel=1e-8)
        assert health.stable is (rob == 100.0)
        low = lower(compiled.graph)
        n = maps.n_states
        w0 = np.zeros(n)
        w0[3] = 1.0
        norms = [float(np.abs(v[:n]).max()) for _, v, _ in run_steps(low, lambda t: w0 if t == 0 else 0.0, 401)]
        rate = (norms[400] / norms[200]) ** (1 / 200)
        assert rate == pytest.approx(health.spectral_radius, rel=2e-2), rob


def test_the_realization_check_holds_the_graph_to_the_controller_the_maps_define(ring_d1):
    """The maps do not meet R(k+1) = A R(k) + B M(k), so no graph reproduces them: the compiler's price and
    the realization check compare with the designed controller's own response (every gain kept), which the
    graph reproduces to round-off, while the maps themselves differ from it by the Delta they carry."""
    maps = ring_d1[100.0]
    compiled = compile_maps(maps)
    check = check_realization(compiled.graph, maps)
    scale = max(abs(r).max() for r in maps.R)
    assert check.max_error <= 2 * compiled.realization_error + 1e-9 * scale
    assert compiled.realization_error <= 1e-8 * scale
    from mesocircuit.realizations import realization_for

    R_ref, _ = approx_local.designed_response(maps, realization_for("sls"))
    gap = max(float(abs(R_ref[k] - maps.R[k]).max()) for k in range(maps.horizon + 1))
    assert gap > 0.01 * scale                                 # the check would fail against the maps themselves


def test_off_by_default_nothing_changes():
    maps = synthesize(ring(), SynthesisProblem(locality=2, comm_speed=1, horizon=20))
    assert maps.approx is None and maps.problem.approx_locality is None
    assert not any("approximate" in note for note in maps.notes)
    assert approx_local.designed_response(maps, None) == (maps.R, maps.M)


def test_the_diagnosis_proposes_it_only_when_checked_stable(monkeypatch, ring_d1):
    with pytest.raises(InfeasibleError) as info:
        synthesize(ring(), SynthesisProblem(**D1))
    diagnosis = info.value.diagnosis
    approx = [r for r in diagnosis.remedies if r.parameter == "approx_locality"]
    assert [r.value for r in approx] == [100.0]
    a = ring_d1[100.0].approx
    assert (f"approximate localization with rob_coeff 100 (--approx-locality 100): gamma = {a.gamma:.3g}, "
            f"implemented loop rho = {a.loop_radius:.4g} (checked: stable)") in diagnosis.remedy_text()
    # a rob_coeff whose implemented loop is unstable is tried, but never proposed
    monkeypatch.setattr(approx_local, "DIAGNOSE_ROB_COEFFS", (1.0,))
    with pytest.raises(InfeasibleError) as info:
        synthesize(ring(), SynthesisProblem(**D1))
    diagnosis = info.value.diagnosis
    assert not [r for r in diagnosis.remedies if r.parameter == "approx_locality"]
    tried = [r for r in diagnosis.tried if r.parameter == "approx_locality"]
    assert len(tried) == 1 and "not stable" in tried[0].detail
    assert "approximate localization" not in diagnosis.remedy_text()


def test_the_diagnosis_skips_it_above_its_size_bound():
    big = ring(n=2000)
    assert approx_local.approx_remedy(big, SynthesisProblem(**D1), synthesize=synthesize) == ()


@pytest.mark.parametrize("value, says", [(-1.0, "must be a finite number > 0"), (0.0, "must be a finite number > 0"),
                                         (float("inf"), "must be a finite number > 0"), ("big", "> 0")])
def test_bad_rob_coeffs_are_refused(value, says):
    with pytest.raises(InputError, match=says):
        SynthesisProblem(**D1, approx_locality=value)


def test_methods_without_the_sls_recursion_are_refused():
    with pytest.raises(InputError, match="approx_locality relaxes the SLS recursion"):
        SynthesisProblem(method="mdesign", **D1, approx_locality=10.0)


def test_other_objectives_are_not_combined_with_it():
    with pytest.raises(InputError, match="approx_locality adds rob_coeff \\* gamma to the H2 cost only"):
        SynthesisProblem(**D1, objective="hinf", approx_locality=10.0)


def test_problems_above_the_size_limit_are_refused(monkeypatch):
    monkeypatch.setattr(approx_local, "MAX_UNKNOWNS", 500)
    with pytest.raises(InputError, match=r"approx_locality: this problem has [\d,]+ unknowns, above the 500"):
        synthesize(ring(), SynthesisProblem(**D1, approx_locality=10.0))


def test_the_flag_and_the_spec_key_reach_the_report(tmp_path, ring_d1):
    import json

    import mesocircuit

    want = ring_d1[100.0].approx
    spec = tmp_path / "ring.toml"
    spec.write_text('[plant]\nkind = "ring"\n[synthesis]\nlocality = 1\ncomm_speed = 1\napprox_locality = 100\n')
    from_file = mesocircuit.run(spec).report
    out = tmp_path / "r.json"
    done = subprocess.run([sys.executable, "-m", "mesocircuit", "compile", "--plant", "ring", "--locality", "1",
                           "--comm-speed", "1", "--approx-locality", "100", "--quiet", "--json", str(out)],
                          capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert f"gamma = {want.gamma:.4g}" in done.stdout
    for report in (from_file, json.loads(out.read_text())):
        assert report["problem"]["approx_locality"] == 100.0
        assert report["approx"]["gamma"] == pytest.approx(want.gamma, rel=1e-6)
        assert report["approx"]["loop_radius"] == pytest.approx(report["health"]["spectral_radius"], rel=1e-8)
        assert report["approx"]["loop_stable"] is True and report["health"]["stable"] is True
    bad = subprocess.run([sys.executable, "-m", "mesocircuit", "compile", "--plant", "ring", "--approx-locality", "-3",
                          "--quiet"], capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and "approx_locality" in bad.stderr and bad.stderr.strip().count("\n") == 0


def test_with_fir_the_graph_is_held_to_its_controller_not_to_a_finite_response():
    """FIR pins only Delta(T) = 0: Delta(0..T-1) still feed back (DESIGN.md section 7), so the designed
    controller's response does not end at T. The realization check compared k > T with 0 and called the
    graph a compiler bug (paper ring: 3.5e-05; a cart chain: 1.7); the graph is right, the check now holds
    it to the controller up to T, as it does without FIR, and to round-off."""
    from _carts import cart_chain

    problem = SynthesisProblem(locality=2, comm_speed=1, horizon=20, fir=True, approx_locality=100.0)
    for plant in (ring(), cart_chain()):
        maps = synthesize(plant, problem)
        compiled = compile_maps(maps)
        check = check_realization(compiled.graph, maps)
        scale = max(abs(r).max() for r in maps.R)
        assert check.max_error <= 2 * compiled.realization_error + 1e-9 * scale, plant.name
        assert np.all(np.isnan(check.per_k[maps.horizon + 1:])), plant.name
        # and the graph keeps running the controller after T (not zero there: the Delta loop feeds back)
        low = lower(compiled.graph)
        n = maps.n_states
        tail = [float(np.abs(v[:n]).max()) for k, v, _ in run_steps(low, lambda t: np.eye(n) if t == 0 else 0.0,
                                                                     2 * maps.horizon + 2, (n,))]
        assert max(tail[maps.horizon + 1:]) > 1e3 * check.max_error, plant.name
