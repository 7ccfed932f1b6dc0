"""The output-feedback circuit (DESIGN.md section 9) on the paper's ring sensed at every node (d = 2) and at the
even nodes (d = 3): executing the compiled graph reproduces the four maps, the classification follows section
9's rules, the implemented loop's health matches the executed loop's growth, the CLI end to end."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from mesocircuit.analysis.outfb import (check_outfb_realization, classify_outfb, outfb_memory, outfb_pathways,
                                        run_outfb)
from mesocircuit.graph.ir import BlockKind, EdgeClass, Role
from mesocircuit.realizations import read_gains, realization_of_graph
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.realizations.output_feedback import outfb_health
from mesocircuit.realizations.output_feedback_loop import L_, M_, N_, R_
from mesocircuit.synthesis import SynthesisProblem, ring
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

CASES = {"all": ("all", 2), "even": ("even", 3)}


def _problem(d):
    return SynthesisProblem(horizon=20, locality=d, comm_speed=1, act_delay=0, fir=False, state_weight=1.0,
                            input_weight=1e-6)


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    sensed, d = CASES[request.param]
    plant = ring()
    maps = synthesize_output_feedback(plant, _problem(d), measurement(plant, sensed, sigma_v=0.1))
    return sensed, d, maps, compile_maps(maps, tol=0.0)


def test_impulses_in_w_and_v_reproduce_the_four_maps(case):
    _, _, maps, compiled = case
    scale = max(abs(np.hstack([x.toarray().ravel() for f in "RNML" for x in getattr(maps, f)])).max(), 1.0)
    rep = check_outfb_realization(compiled.graph, maps)
    assert rep.steps == maps.horizon + 1
    assert rep.max_error <= 1e-9 * scale
    # the maps-level response priced the same gains: it agrees (tol 0 keeps every gain)
    assert compiled.realization_error <= 1e-9 * scale
    # v enters: an impulse in v moves the loop (N, L are not zero), so the check compared something
    assert max(abs(x).max() for x in maps.L) > 1e-3


def test_read_back_returns_the_compiled_gains(case):
    _, _, maps, compiled = case
    assert realization_of_graph(compiled.graph).name == "output-feedback"
    g = read_gains(compiled.graph)
    T = maps.horizon
    for which, f, ks in ((R_, "R", range(2, T + 1)), (M_, "M", range(1, T + 1)), (N_, "N", range(1, T + 1)),
                         (L_, "L", range(0, T + 1))):
        shape = getattr(maps, f)[0].shape
        got = g.elements(which, T + 1, *shape)
        for k in ks:
            assert np.array_equal(got[k].toarray(), getattr(maps, f)[k].toarray())


def _expected_counts(sensed, d):
    """Section 9's rules on the ring (8 nodes, actuators at the even nodes): every node has a beta with R gains
    (predictive); node i reads beta_j within d hops (communicative); N reads y within d hops, L (at actuated
    nodes) within d + 1 (sensor sharing); forward at the 4 actuated nodes."""
    n = 8
    hop = lambda i, j: min(abs(i - j), n - abs(i - j))   # noqa: E731
    sensors = [q for q in range(n) if sensed == "all" or q % 2 == 0]
    comm = sum(1 for i in range(n) for j in range(n) if j != i and hop(i, j) <= d)
    share = sum(1 for i in range(n) for q in sensors if q != i and hop(i, q) <= (d + 1 if i % 2 == 0 else d))
    return {"forward": 4, "predictive": n, "communicative": comm, "sensor_sharing": share}


def test_classification_counts_follow_section_9(case):
    sensed, d, maps, compiled = case
    graph = compiled.graph
    paths = outfb_pathways(graph, maps)
    want = _expected_counts(sensed, d)
    assert paths.allowed == want
    assert paths.realized == want
    # internal feedback outnumbers the forward path
    assert paths.realized["predictive"] + paths.realized["communicative"] > paths.realized["forward"]
    cls = classify_outfb(graph)
    assert cls.mismatch.size == 0
    # a link carrying beta is a communicative IFP; one carrying y is sensor sharing, on the forward path
    links = np.flatnonzero(graph.kind == BlockKind.LINK)
    out_of = {int(b): cls.derived[graph.src == b] for b in links}
    for b in links:
        want_cls = EdgeClass.COMMUNICATIVE_IFP if graph.role[b] == Role.LINK else EdgeClass.FORWARD
        assert np.all(out_of[int(b)] == want_cls)
    assert cls.sensor_sharing == int(np.count_nonzero(graph.role[links] == Role.Y_LINK))
    # the edges out of R gains are predictive, those into beta from N gains forward
    r = np.flatnonzero(graph.role == Role.R_GAIN)
    assert np.all(cls.derived[np.isin(graph.src, r)] == EdgeClass.PREDICTIVE_IFP)
    mem = outfb_memory(graph)
    assert mem.total_cells == int(np.count_nonzero(graph.kind == BlockKind.DELAY))


def test_health_matches_executed_growth(case):
    _, _, maps, compiled = case
    graph = compiled.graph
    h = outfb_health(graph)
    assert h.stable is True and 0 < h.spectral_radius < 1
    # executed: a generic initial push (w and v at t = 0), run long; the growth per step tends to rho
    n, p = maps.plant.n_states, maps.measurement.n_sensors
    rng = np.random.default_rng(0)
    w0, v0 = rng.standard_normal((n, 1)), rng.standard_normal((p, 1))
    steps = 400
    norms = np.array([np.linalg.norm(x) for _, x, _ in run_outfb(graph, lambda t: w0 if t == 0 else 0.0,
                                                                    lambda t: v0 if t == 0 else 0.0, steps, 1)])
    growth = (norms[-1] / norms[-101]) ** (1 / 100)
    assert growth == pytest.approx(h.spectral_radius, rel=2e-2)


def test_state_feedback_maps_are_refused_by_the_output_feedback_realization():
    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.core.errors import InputError
    from mesocircuit.synthesis import synthesize

    maps = synthesize(ring(), _problem(2))
    with pytest.raises(InputError, match="OutputFeedbackMaps"):
        compile_maps(maps, realization="output-feedback")


def _cli(*args):
    from pathlib import Path

    spec = Path(__file__).resolve().parents[2] / "mesocircuit" / "examples" / "paper_ring.toml"
    return subprocess.run([sys.executable, "-m", "mesocircuit.cli", "compile", str(spec), *args], capture_output=True,
                          text=True, timeout=300)


def test_cli_output_feedback_even_sensors_end_to_end():
    ok = _cli("--feedback", "output", "--sensed", "even", "--locality", "3")
    assert ok.returncode == 0, ok.stderr
    assert "H2 cost 25.2069" in ok.stdout
    assert "    communicative IFP         48         48" in ok.stdout and "    IFP / forward          14.00      14.00" in ok.stdout
    assert "realization check" in ok.stdout and "causality: ok" in ok.stdout
    bad = _cli("--feedback", "output", "--sensed", "even", "--locality", "2")
    assert bad.returncode == 3
    assert "sense more nodes: also at 1, 3, 5, 7 (checked: feasible)" in bad.stderr
    stray = _cli("--sensed", "even")
    assert stray.returncode == 2 and "--feedback output" in stray.stderr
