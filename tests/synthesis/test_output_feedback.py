"""Output-feedback SLS synthesis (DESIGN.md section 9): the known ring results, the exact paths agreeing,
the maps meeting section 9, checked infeasibility remedies, the centralized reference, the peer (SLSpy)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.core.errors import InfeasibleError, InputError
from mesocircuit.synthesis import Plant, SynthesisProblem, chain, ring, synthesize
from mesocircuit.synthesis.outfb import (Measurement, measurement, residuals, supports,
                                         synthesize_output_feedback)

SLSPY = Path(__file__).resolve().parents[3] / "shared" / "peers" / "SLSpy"
if not SLSPY.is_dir():
    SLSPY = Path("/work/shared/peers/SLSpy")


def _paper_problem(d=2, **changes):
    """examples/paper_ring.toml's problem: T = 20, c = 1, a = 0, truncated, Q = I, R_u = 1e-6."""
    base = dict(horizon=20, locality=d, comm_speed=1, act_delay=0, fir=False, state_weight=1.0, input_weight=1e-6)
    base.update(changes)
    return SynthesisProblem(**base)


@pytest.fixture(scope="module")
def paper_ring():
    return ring()


@pytest.mark.parametrize("d, sensed, sigma_v, known", [
    (2, "all", 0.1, 13.935678),   # DESIGN.md section 9, independent cvxpy reference
    (3, "even", 0.1, 25.206968),
])
def test_known_ring_costs(paper_ring, d, sensed, sigma_v, known):
    maps = synthesize_output_feedback(paper_ring, _paper_problem(d), measurement(paper_ring, sensed, sigma_v=sigma_v))
    assert maps.h2_cost == pytest.approx(known, abs=1e-6)
    assert maps.feasibility_residual.max() < 1e-10


@pytest.mark.parametrize("d", [2, 3])
def test_every_state_sensed_exactly_equals_state_feedback(paper_ring, d):
    """C = I, sigma_v = 0 contains the state-feedback problem: the same optimum (13.807892 at d = 2,
    13.447681 at d = 3), and the same normalized cost (the reference is then the LQR cost)."""
    state = synthesize(paper_ring, _paper_problem(d))
    out = synthesize_output_feedback(paper_ring, _paper_problem(d), measurement(paper_ring, "all", sigma_v=0.0))
    assert out.h2_cost == pytest.approx(state.h2_cost, rel=1e-8)
    assert out.reference_cost == pytest.approx(state.lqr_cost, rel=1e-9)
    assert out.h2_cost == pytest.approx({2: 13.807892, 3: 13.447681}[d], abs=1e-6)


def test_exact_paths_agree(paper_ring):
    """The sparse supernodal KKT, the proximal-multiplier qdldl KKT and the independent dense cvxpy
    formulation give the same optimum (1e-8 relative) and, the optimum being unique at sigma_v > 0,
    the same maps."""
    problem, meas = _paper_problem(2), measurement(paper_ring, "all", sigma_v=0.1)
    runs = {s: synthesize_output_feedback(paper_ring, problem, meas, solver=s) for s in ("sparse", "kkt", "cvxpy")}
    costs = np.array([r.h2_cost for r in runs.values()])
    assert np.ptp(costs) <= 1e-8 * costs.max()
    ref = runs["cvxpy"]
    for r in (runs["sparse"], runs["kkt"]):
        for f in "RNML":
            a = sp.hstack(getattr(r, f), format="csr")
            b = sp.hstack(getattr(ref, f), format="csr")
            assert abs(a - b).max() <= 1e-5 * max(1.0, abs(b).max())


def test_maps_meet_section_9_and_stay_on_their_supports(paper_ring):
    problem, meas = _paper_problem(2), measurement(paper_ring, "even", sigma_v=0.1)
    problem = problem.replace(locality=3)
    maps = synthesize_output_feedback(paper_ring, problem, meas)
    feas, tails = residuals(paper_ring, meas, maps.maps(), fir=False)
    assert feas.max() < 1e-10
    assert maps.R[1].toarray() == pytest.approx(np.eye(8))
    assert maps.R[0].nnz == maps.N[0].nnz == maps.M[0].nnz == 0
    assert maps.L[0].nnz > 0  # u(t) reads y(t)
    sup = supports(paper_ring, problem, meas)
    hops = dict(nx.all_pairs_shortest_path_length(paper_ring.topology))
    for k in range(problem.T + 1):
        for f, rows_node, cols_node in (("R", paper_ring.state_node, paper_ring.state_node),
                                        ("N", paper_ring.state_node, meas.sensor_node),
                                        ("M", paper_ring.actuator_node, paper_ring.state_node),
                                        ("L", paper_ring.actuator_node, meas.sensor_node)):
            mat = sp.coo_array(getattr(maps, f)[k])
            allowed = sup.mask(f, k)
            assert all(allowed[i, j] for i, j in zip(mat.row, mat.col))
            radius = (min(3, k) if k > 0 else -1) if f != "L" else min(4, k + 1)
            worst = max((hops[rows_node[i]][cols_node[j]] for i, j in zip(*allowed.nonzero())), default=-1)
            assert worst <= radius
    # L reaches one hop further than M: it cancels M(k) A's spread (section 9)
    reach = {f: max(hops[paper_ring.actuator_node[i]][(meas.sensor_node if f == "L" else paper_ring.state_node)[j]]
                    for i, j in zip(*sup.mask(f, 5).nonzero())) for f in ("M", "L")}
    assert reach == {"M": 3, "L": 4}


def test_even_nodes_at_d2_are_infeasible_with_checked_remedies(paper_ring):
    meas = measurement(paper_ring, "even", sigma_v=0.1)
    with pytest.raises(InfeasibleError) as info:
        synthesize_output_feedback(paper_ring, _paper_problem(2), meas)
    diagnosis = info.value.diagnosis
    assert diagnosis.cause == "sensing"
    labels = [r.label for r in diagnosis.remedies]
    assert "sense more nodes: also at 1, 3, 5, 7" in labels and "locality d = 3" in labels
    assert "(checked: feasible)" in str(info.value)
    # every remedy offered really is feasible, and nothing that failed is offered
    assert all(r.feasible for r in diagnosis.remedies)
    assert any(not r.feasible for r in diagnosis.tried)
    widened = synthesize_output_feedback(paper_ring, _paper_problem(3), meas)
    assert np.isfinite(widened.h2_cost)


def test_reference_equals_long_horizon_unconstrained_sls():
    """The centralized reference (Kalman current estimator + LQR) is what an unconstrained output-feedback
    SLS design approaches as T grows: a partially sensed, partially actuated unstable chain with noisy
    sensors."""
    plant = chain(n=4, spectral_radius=1.2, actuated="even")
    meas = measurement(plant, "odd", sigma_v=0.5, sigma_w=1.0)
    problem = SynthesisProblem(horizon=40, locality=None, comm_speed=None, input_weight=1.0)
    maps = synthesize_output_feedback(plant, problem, meas)
    assert maps.h2_cost == pytest.approx(maps.reference_cost, rel=1e-6)
    short = synthesize_output_feedback(plant, problem.replace(horizon=8), meas)
    assert short.h2_cost < maps.h2_cost * (1 - 1e-6)  # the truncated problem relaxes the infinite one


def test_reference_rises_with_measurement_noise(paper_ring):
    costs = [synthesize_output_feedback(paper_ring, _paper_problem(2), measurement(paper_ring, "all", sigma_v=s)
                                        ).reference_cost for s in (0.0, 0.1, 1.0)]
    assert costs[0] < costs[1] < costs[2]


def test_measurement_from_sensed_sets(paper_ring):
    meas = measurement(paper_ring, "odd")
    assert meas.sensor_node.tolist() == [1, 3, 5, 7]
    assert meas.C.toarray() == pytest.approx(np.eye(8)[[1, 3, 5, 7]])
    assert meas.sigma_v == 0.1 and meas.sigma_w == 1.0
    assert measurement(paper_ring, [6, 2]).sensor_node.tolist() == [2, 6]


@pytest.mark.parametrize("bad, words", [
    (dict(sensed=[9]), "out of range"),
    (dict(sensed="most"), "sensed set"),
    (dict(sigma_v=-1.0), "sigma_v"),
])
def test_bad_measurement_is_an_input_error(paper_ring, bad, words):
    args = dict(sensed="all", sigma_v=0.1)
    args.update(bad)
    with pytest.raises(InputError, match=words):
        measurement(paper_ring, **args)


def test_measurement_of_the_wrong_width_is_refused(paper_ring):
    meas = Measurement(C=np.eye(5), sensor_node=np.arange(5))
    with pytest.raises(InputError, match="5 columns but the plant has 8 states"):
        synthesize_output_feedback(paper_ring, _paper_problem(2), meas)


def test_realization_reproduces_the_four_maps(paper_ring):
    """Section 9's controller (beta summers, delay lines of beta and y) run with the plant reproduces
    R, M for an impulse in w and N, L for an impulse in v, up to T: what phase 2's compiler lowers."""
    maps = synthesize_output_feedback(paper_ring, _paper_problem(2), measurement(paper_ring, "all", sigma_v=0.1))
    A, B, C = paper_ring.dense_A(), paper_ring.dense_B(), maps.measurement.C.toarray()
    R, N, M, L = ([x.toarray() for x in getattr(maps, f)] for f in "RNML")
    T, n = maps.horizon, 8
    for source, want_x, want_u in (("w", R, M), ("v", N, L)):
        j = 3
        x = np.zeros(n)
        beta, ys, us, xs = [np.zeros(n)], [], [], []
        for t in range(T + 1):
            y = C @ x + (np.eye(n)[j] if source == "v" and t == 0 else 0)
            ys.append(y)
            u = sum(M[k] @ beta[t + 1 - k] for k in range(1, T + 1) if t + 1 - k >= 0) + \
                sum(L[k] @ ys[t - k] for k in range(0, T + 1) if t - k >= 0)
            nxt = -sum(R[k] @ beta[t + 2 - k] for k in range(2, T + 1) if 0 <= t + 2 - k <= t) - \
                sum(N[k] @ ys[t + 1 - k] for k in range(1, T + 1) if t + 1 - k >= 0)
            beta.append(nxt)
            xs.append(x)
            us.append(u)
            x = A @ x + B @ u + (np.eye(n)[j] if source == "w" and t == 0 else 0)
        # w(0) = e_j: x(t) = R(t) e_j, u(t) = M(t) e_j; v(0) = e_j: x(t) = N(t) e_j, u(t) = L(t) e_j
        for t in range(T + 1):
            assert xs[t] == pytest.approx(want_x[t][:, j], abs=1e-9)
            assert us[t] == pytest.approx(want_u[t][:, j], abs=1e-9)


def _assert_our_cost_equals_slspy(path):
    """SLSpy's output_fdbk_example as stored by benchmarks/store_slspy_reference.py (10-state doubly
    stochastic chain, rho = 1, alpha = 0.2, every state actuated and sensed, FIR T = 20, its LQ objective:
    Q = I, R_u = I, no measurement noise) against ours with --locality none --comm-speed inf --fir at
    sigma_v = 0 (SLSpy adds w and v inside one norm; at sigma_v = 0 that does not matter)."""
    stored = np.load(path)
    A, B, C = stored["A"], stored["B"], stored["C"]
    n = A.shape[0]
    assert np.array_equal(C, np.eye(n)) and np.array_equal(B, np.eye(n))  # every state actuated and sensed
    plant = Plant(A=A, B=B, state_node=np.arange(n), actuator_node=np.arange(n), topology=nx.path_graph(n))
    problem = SynthesisProblem(horizon=int(stored["horizon"]), locality=None, comm_speed=None, fir=True,
                               input_weight=1.0)
    ours = synthesize_output_feedback(plant, problem, measurement(plant, "all", sigma_v=0.0))
    assert ours.h2_cost == pytest.approx(float(stored["slspy_cost"]), rel=1e-6)


@pytest.mark.skipif(not (SLSPY / "slspy").is_dir(), reason="SLSpy snapshot (../shared/peers/SLSpy) is absent")
def test_cost_equals_slspy_output_feedback_example(tmp_path):
    """SLSpy's own code, run now from the snapshot (benchmarks/store_slspy_reference.py), against ours."""
    pytest.importorskip("cvxpy")
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "store_slspy_reference.py"
    out = tmp_path / "slspy.npz"
    done = subprocess.run([sys.executable, str(script), "--slspy", str(SLSPY), "--out", str(out)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    _assert_our_cost_equals_slspy(out)


def test_cost_equals_the_stored_slspy_output_feedback_example():
    """The twin for a clone without the snapshot: the plant and SLSpy's cost stored in tests/data by the
    same script, our cost equal to 1e-6."""
    _assert_our_cost_equals_slspy(Path(__file__).resolve().parents[1] / "data" / "slspy_output_feedback_example.npz")
