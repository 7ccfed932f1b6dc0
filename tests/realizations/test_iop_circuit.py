"""The IOP controller u = Z^-1 Y y as a circuit (realizations/iop.py): executed with the plant, the compiled graph
reproduces the IOP's closed-loop maps (exactly on an FIR plant, and up to the first dropped plant tap on any
stable one); its wiring classifies as the compiler meant; its loop's radius is that of the closed loop written
out as one state-space matrix here."""

import networkx as nx
import numpy as np
import pytest

import mesocircuit as mc
from mesocircuit.analysis.causality import check_causality
from mesocircuit.analysis.iop import classify_iop, iop_memory, iop_pathways
from mesocircuit.analysis.outfb import check_outfb_realization
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.realizations.iop import iop_health
from mesocircuit.synthesis.outfb.iop import synthesize_iop
from mesocircuit.synthesis.outfb import measurement
from mesocircuit.synthesis.plant import Plant


def _cascade(n=5):
    """x_{i+1}(t+1) = 0.9 x_i(t): A nilpotent, so G = C (zI - A)^-1 B is FIR and the IOP sees all of it."""
    actuated = np.arange(0, n, 2)
    return Plant(A=0.9 * np.eye(n, k=-1), B=np.eye(n)[:, actuated], state_node=np.arange(n), actuator_node=actuated,
                 topology=nx.path_graph(n), name="cascade")


def test_on_an_fir_plant_the_graph_reproduces_every_iop_map_exactly():
    plant = _cascade()
    maps = synthesize_iop(plant, mc.SynthesisProblem(horizon=12, input_weight=1.0), measurement(plant, "all", sigma_v=0.1),
                          taps=6)   # G(6) = C A^5 B = 0: all of G
    assert maps.tail == 0.0 and max(np.abs(y.toarray()).max() for y in maps.Y) > 0.1
    compiled = compile_maps(maps)
    assert compiled.realization == "iop"
    check = check_outfb_realization(compiled.graph, maps, grouping="none")
    assert check.steps == 13 and check.max_error < 1e-12


@pytest.mark.parametrize("sensed, taps", [("all", 5), ("even", 4)])
def test_on_a_stable_chain_the_graph_agrees_with_the_maps_up_to_the_dropped_taps(sensed, taps):
    """The loop with the real plant and the IOP's loop on its `taps` taps differ only from tap `taps` on: exactly
    equal before it, and close after it (the first dropped tap's norm sets the scale)."""
    plant = mc.chain(6, spectral_radius=0.5)
    maps = synthesize_iop(plant, mc.SynthesisProblem(horizon=16, input_weight=1.0),
                          measurement(plant, sensed, sigma_v=0.1), taps=taps)
    graph = compile_maps(maps).graph
    assert check_outfb_realization(graph, maps, steps=taps, grouping="none").max_error < 1e-12
    later = check_outfb_realization(graph, maps, grouping="none").max_error
    assert 1e-9 < later < maps.tail


def test_the_wiring_classifies_as_meant_and_the_counts_follow_the_circuit():
    plant = mc.chain(6, spectral_radius=0.5)
    meas = measurement(plant, "even", sigma_v=0.1)
    maps = synthesize_iop(plant, mc.SynthesisProblem(horizon=16, input_weight=1.0), meas, taps=4)
    graph = compile_maps(maps).graph
    cls = classify_iop(graph)
    assert cls.mismatch.size == 0 and cls.counts["PREDICTIVE_IFP"] > 0 and cls.counts["COMMUNICATIVE_IFP"] > 0
    caus = check_causality(graph)
    assert caus.ok and caus.n_loops == 0
    pw = iop_pathways(graph, maps).realized
    # every actuator feeds its own past back (Z), and each reads the other two nodes' actions (3 x 2 pairs)
    assert pw == {"forward": 3, "predictive": 3, "communicative": 6, "sensor_sharing": 6}
    mem = iop_memory(graph)
    assert mem.total_cells == int(mem.cells_y.sum() + mem.cells_u.sum()) > 0 and mem.links_u == 6


def _closed_loop_matrix(plant, meas, maps):
    """The loop as one matrix on xi(t) = [x(t); y(t-1..t-T); u(t-1..t-T)], written from u = sum Y y - sum Z u."""
    A, B, C = (m.toarray() for m in (plant.A, plant.B, meas.C))
    Y, Z = [y.toarray() for y in maps.Y], [z.toarray() for z in maps.Z]
    n, m, p, T = A.shape[0], B.shape[1], C.shape[0], maps.horizon
    size = n + T * p + T * m
    ys, us = n, n + T * p

    def u_row():   # u(t) as a row block over xi(t)
        row = np.zeros((m, size))
        row[:, :n] = Y[0] @ C
        for k in range(1, T + 1):
            row[:, ys + (k - 1) * p:ys + k * p] += Y[k]
            row[:, us + (k - 1) * m:us + k * m] -= Z[k]
        return row

    F = np.zeros((size, size))
    U = u_row()
    F[:n] = A @ np.eye(n, size) + B @ U
    F[ys:ys + p, :n] = C
    for k in range(1, T):
        F[ys + k * p:ys + (k + 1) * p, ys + (k - 1) * p:ys + k * p] = np.eye(p)
        F[us + k * m:us + (k + 1) * m, us + (k - 1) * m:us + k * m] = np.eye(m)
    F[us:us + m] = U
    return F


def test_the_health_radius_is_that_of_the_loop_written_out():
    plant = mc.ring(5, spectral_radius=0.7, actuated="all")
    meas = measurement(plant, "odd", sigma_v=0.1)
    maps = synthesize_iop(plant, mc.SynthesisProblem(horizon=8, input_weight=1.0), meas, taps=3)
    health = iop_health(compile_maps(maps, tol=0.0).graph)
    want = float(np.abs(np.linalg.eigvals(_closed_loop_matrix(plant, meas, maps))).max())
    assert health.stable is True and health.spectral_radius == pytest.approx(want, rel=1e-8)


def test_both_executors_run_the_iop_graph_alike_and_as_the_maps_say():
    """The block-by-block interpreter and the vectorized step agree on the IOP graph (to 1e-12), and an impulse in w
    gives x(k) = R(k) e_j, u(k) = M(k) e_j of the IOP's maps on the FIR plant."""
    from mesocircuit.graph.execute import simulate

    plant = _cascade()
    maps = synthesize_iop(plant, mc.SynthesisProblem(horizon=10, input_weight=1.0), measurement(plant, "even"), taps=6)
    graph = compile_maps(maps).graph
    w = np.zeros((11, plant.n_states))
    w[0, 2] = 1.0
    fast, slow = simulate(graph, w, executor="vectorized"), simulate(graph, w, executor="reference")
    assert np.abs(fast.x - slow.x).max() < 1e-12 and np.abs(fast.u - slow.u).max() < 1e-12
    for k in range(11):
        assert np.abs(fast.x[k] - maps.R[k].toarray()[:, 2]).max() < 1e-12
        assert np.abs(fast.u[k] - maps.M[k].toarray()[:, 2]).max() < 1e-12


def test_a_notebook_shows_an_iop_controller_as_the_viewer_page():
    import html
    import json
    import re

    from mesocircuit.synthesis.families import ring
    from mesocircuit.synthesis.problem import SynthesisProblem

    plant = ring(6, spectral_radius=0.8, actuated="even")
    compiled = compile_maps(synthesize_iop(plant, SynthesisProblem(horizon=20), measurement(plant)))
    page = compiled._repr_html_()   # a notebook's display: the viewer in an iframe
    assert page.startswith("<iframe srcdoc=") and "does not draw" not in page
    inner = html.unescape(page.split('srcdoc="', 1)[1].split('" style=', 1)[0])
    data = json.loads(re.search(r'<script id="mc-data" type="application/json">(.*?)</script>', inner, re.S).group(1))
    realized = iop_pathways(compiled.graph, compiled.maps).realized
    assert data["method"] == "iop-output-feedback" and data["report"]["pathways"]["realized"] == realized
    assert sum(data["nodes"]["communicative_in"]) == realized["communicative"] > 0
