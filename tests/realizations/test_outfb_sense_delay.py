"""The sensing delay s in the output-feedback circuit (DESIGN.md sections 3 and 9): every measurement y_q reaches
its own node's controller through one latency-s element, as state feedback's sensors do, so memory, the link
elements, causality and the realization check count it. On the paper's ring, every node sensed, d = 4 (d = 2 and
3 are infeasible with s >= 1), c = 1, T = 12, with s = 1 and 2: the element counts follow section 4's rules worked
by hand, impulses in w and v reproduce the four maps, and the health pass equals the executed loop's growth."""

from __future__ import annotations

import numpy as np
import pytest

from mesocircuit.analysis.causality import check_causality
from mesocircuit.analysis.outfb import check_outfb_realization, classify_outfb, outfb_memory, run_outfb
from mesocircuit.analysis.outfb_report import outfb_report
from mesocircuit.graph.ir import BlockKind, EdgeClass, Role
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.realizations.output_feedback import outfb_health
from mesocircuit.synthesis import SynthesisProblem, ring
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

T, D, NODES = 12, 4, 8


@pytest.fixture(scope="module", params=[1, 2])
def case(request):
    s = request.param
    plant = ring()
    problem = SynthesisProblem(horizon=T, locality=D, comm_speed=1, act_delay=0, sense_delay=s, fir=False,
                               input_weight=1e-6)
    maps = synthesize_output_feedback(plant, problem, measurement(plant, "all", sigma_v=0.1))
    return s, maps, compile_maps(maps, tol=0.0)


def _hand_counts(s):
    """Section 4's rules on the 8-ring (c = 1, a = 0: lambda(h) = max(0, h - 1)) with d = 4, so every node reads
    every beta_j and every y_q: one link per remote source of latency lambda; a beta line holds lags lambda + 1 ..
    T - 1 (R(T) reads lag T - 1, M(k) only up to T - 1 - s), a y line lags lambda + 1 .. T (N(T) reads lag T);
    plus one sensing element of s steps per sensor."""
    hop = lambda i, j: min(abs(i - j), NODES - abs(i - j))   # noqa: E731
    lat = [max(0, hop(i, j) - 1) for i in range(NODES) for j in range(NODES)]
    remote = [max(0, hop(i, j) - 1) for i in range(NODES) for j in range(NODES) if i != j]
    return {"cells_beta": sum(T - 1 - x for x in lat), "cells_y": sum(T - x for x in lat),
            "links": len(remote), "link_latency": sum(remote), "sensing": NODES, "sense_elements": NODES * s}


def test_each_measurement_reaches_its_node_through_one_s_step_element(case):
    s, maps, compiled = case
    g = compiled.graph
    sense = np.flatnonzero(g.role == Role.SENSE)
    assert sense.size == maps.measurement.n_sensors
    assert np.all(g.latency()[sense] == s)
    # each sits at its sensor's node and is fed by that sensor's measurement summer only
    y = np.flatnonzero((g.kind == BlockKind.SUMMER) & (g.role == Role.Y))
    y_of = {int(g.index[b]): int(b) for b in y}
    for b in sense:
        q = int(g.source[b])
        assert g.node[b] == maps.measurement.sensor_node[q]
        assert g.src[g.dst == b].tolist() == [y_of[q]]
    # and nothing reads the measurement summers except the sensing elements
    assert set(g.dst[np.isin(g.src, y)].tolist()) == set(sense.tolist())


def test_memory_counts_follow_the_hand_worked_rules(case):
    s, _, compiled = case
    want = _hand_counts(s)
    mem = outfb_memory(compiled.graph)
    assert int(mem.cells_beta.sum()) == want["cells_beta"]
    assert int(mem.cells_y.sum()) == want["cells_y"]
    assert mem.links_beta == want["links"] and mem.links_y == want["links"]
    assert mem.sensing == want["sensing"] and mem.sense_elements == want["sense_elements"]
    # the link delay elements hold the network's latencies and the s steps of every sensing element
    assert mem.link_elements == 2 * want["link_latency"] + want["sense_elements"]
    assert mem.total == want["cells_beta"] + want["cells_y"] + mem.link_elements
    text = outfb_report(compiled)
    assert f"sensing delay s = {s}" in text
    assert f"{mem.link_elements} link delay elements ({NODES * s} of them in {NODES} sensing elements" in text


def test_gains_record_lags_from_the_measurement_and_causality_holds(case):
    s, maps, compiled = case
    g = compiled.graph
    # L(k) reads y_q(t - k): k steps from the measurement, s of them inside the sensing element
    ell = np.flatnonzero(g.role == Role.L_GAIN)
    assert np.array_equal(g.lag[ell], g.k[ell])
    assert g.k[ell].min() >= s   # the support: L(k) = 0 for k < s
    # M(k) reads beta(t + 1 - k) with beta running s behind: lag k - 1 - s of the beta summer
    m = np.flatnonzero(g.role == Role.M_GAIN)
    assert np.array_equal(g.lag[m], g.k[m] - 1 - s)
    caus = check_causality(g)
    assert caus.ok, caus.messages[:3]
    cls = classify_outfb(g)
    assert cls.mismatch.size == 0
    # the sensing element is on the forward path, not a link between nodes
    sense = np.flatnonzero(g.role == Role.SENSE)
    assert np.all(cls.derived[np.isin(g.src, sense) | np.isin(g.dst, sense)] == EdgeClass.FORWARD)
    assert cls.beta_links == cls.sensor_sharing == _hand_counts(s)["links"]


def test_impulses_in_w_and_v_reproduce_the_four_maps(case):
    s, maps, compiled = case
    scale = max(max(abs(x).max() for x in getattr(maps, f)) for f in "RNML")
    rep = check_outfb_realization(compiled.graph, maps)
    assert rep.steps == T + 1
    assert rep.max_error <= 1e-9 * scale
    # the delay matters: M and L are zero for their first s lags, and nonzero after
    assert max(abs(maps.L[k]).max() for k in range(s)) == 0 and abs(maps.L[s]).max() > 1e-6
    assert max(abs(maps.M[k]).max() for k in range(1, s + 1)) == 0 and abs(maps.M[s + 1]).max() > 1e-6


def test_health_equals_the_executed_loops_growth(case):
    s, maps, compiled = case
    h = outfb_health(compiled.graph)
    assert h.stable is True and 0 < h.spectral_radius < 1
    n, p = maps.plant.n_states, maps.measurement.n_sensors
    rng = np.random.default_rng(1)
    w0, v0 = rng.standard_normal((n, 1)), rng.standard_normal((p, 1))
    steps = 400
    norms = np.array([np.linalg.norm(x) for _, x, _ in run_outfb(compiled.graph, lambda t: w0 if t == 0 else 0.0,
                                                                    lambda t: v0 if t == 0 else 0.0, steps, 1)])
    growth = (norms[-1] / norms[-101]) ** (1 / 100)
    assert growth == pytest.approx(h.spectral_radius, rel=2e-2)
