"""Executing the compiled graph with its plant reproduces the closed-loop maps it came from:
x(k) = R(k) e_j and u(k) = M(k) e_j for an impulse at every state j (DESIGN.md section 6)."""


import numpy as np
import pytest

from mesocircuit.analysis import check_realization
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InputError
from mesocircuit.graph import BlockKind
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize

from _tolerance import maps_tol


@pytest.fixture(scope="module")
def fir():
    maps = synthesize(ring(actuated="all"), SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=10,
                                                             fir=True, input_weight=1.0))
    return compile_maps(maps)


def test_paper_ring_reproduces_r_and_m_up_to_t(paper_graph, paper_maps):
    report = check_realization(paper_graph, paper_maps)
    assert report.steps == 21 and report.per_k.shape == (21,)
    assert report.grouping == "none" and report.runs == 8
    # the remaining error is the price of the compiler's tolerance (far below the maps' scale), and
    # beyond round-off nothing more
    price = paper_graph.provenance.realization_error
    assert price <= maps_tol(paper_maps)
    assert report.max_error <= 1.01 * price + maps_tol(paper_maps)


def test_fir_ring_reproduces_r_and_m_and_stays_at_zero_after_t(fir):
    report = check_realization(fir.graph, fir.maps)
    assert report.fir and report.steps == 22
    tol = fir.realization_error + maps_tol(fir.maps)
    assert report.max_error <= tol
    assert np.all(report.per_k[11:] <= tol)     # compared against zero after T = 10


def test_superposed_impulses_give_the_same_verdict(fir, paper_compiled):
    for compiled in (fir, paper_compiled):
        alone = check_realization(compiled.graph, compiled.maps, grouping="none")
        grouped = check_realization(compiled.graph, compiled.maps, grouping="support")
        # superposed impulses add round-off of the other columns, nothing else
        assert abs(grouped.max_error - alone.max_error) <= maps_tol(compiled.maps)
        assert grouped.max_error <= 1.01 * compiled.realization_error + maps_tol(compiled.maps)


def test_a_corrupted_gain_is_caught(paper_graph, paper_maps):
    g = paper_graph
    gains = g.blocks_of(BlockKind.GAIN)
    value = g.value.copy()
    value[gains[len(gains) // 2]] *= 1.01
    bad = g.rebuilt(value=value)
    for grouping in ("none", "support"):
        assert check_realization(bad, paper_maps, grouping=grouping).max_error > 1e-6


def test_mdesign_and_lqr_realize_their_maps(mdesign_compiled, lqr_compiled):
    # M-Design is open loop in w: a dropped 1e-10 gain grows with the unstable plant (1.8^k)
    md = mdesign_compiled
    price = md.graph.provenance.realization_error
    assert check_realization(md.graph, md.maps).max_error <= 1.01 * price + maps_tol(md.maps)
    lqr = lqr_compiled
    assert check_realization(lqr.graph, lqr.maps).max_error <= 1.01 * lqr.realization_error + maps_tol(lqr.maps)


def test_without_maps_the_check_refuses_with_the_reason(paper_graph):
    with pytest.raises(InputError, match="needs the closed-loop maps"):
        check_realization(paper_graph, None)


def test_maps_of_another_graph_are_refused(paper_graph, lqr_compiled):
    with pytest.raises(InputError, match="do not belong to this graph"):
        check_realization(paper_graph, lqr_compiled.maps)
