"""Edge classes come from the wiring and agree with what the compiler meant, on all three methods."""


import numpy as np
import pytest

from mesocircuit.analysis import ClassificationMismatch, classify_edges
from mesocircuit.core.errors import MesocircuitError
from mesocircuit.graph import BlockKind, EdgeClass, Role


def test_structure_agrees_with_the_compiler_on_sls_mdesign_and_lqr(paper_graph, mdesign_graph, lqr_graph):
    for graph in (paper_graph, mdesign_graph, lqr_graph):
        result = classify_edges(graph)          # raises on any disagreement
        assert result.mismatched.size == 0
        assert sum(result.counts.values()) == graph.n_edges


def test_only_sls_has_internal_feedback(paper_graph, mdesign_graph, lqr_graph):
    sls = classify_edges(paper_graph).counts
    assert sls["PREDICTIVE_IFP"] > 0 and sls["COMMUNICATIVE_IFP"] > 0
    for graph in (mdesign_graph, lqr_graph):
        counts = classify_edges(graph).counts
        # their links carry the sensed w or x: forward information
        assert counts["PREDICTIVE_IFP"] == 0 and counts["COMMUNICATIVE_IFP"] == 0
        assert np.count_nonzero(graph.kind == BlockKind.LINK) > 0


def test_predictive_loop_and_links_are_classified_as_the_paper_draws_them(paper_graph):
    g = paper_graph
    cls = classify_edges(g).edge_class
    into_delta = g.role[g.dst] == Role.DELTA
    from_xhat = g.role[g.src] == Role.XHAT
    assert np.all(cls[into_delta & from_xhat] == EdgeClass.PREDICTIVE_IFP)    # x-hat -> delta-hat (-)
    assert np.all(cls[into_delta & (g.kind[g.src] == BlockKind.SENSOR)] == EdgeClass.FORWARD)
    assert np.all(cls[g.role[g.dst] == Role.XHAT] == EdgeClass.PREDICTIVE_IFP)  # R gains -> x-hat
    touches_link = (g.kind[g.src] == BlockKind.LINK) | (g.kind[g.dst] == BlockKind.LINK)
    assert np.all(cls[touches_link] == EdgeClass.COMMUNICATIVE_IFP)
    plant = (g.kind[g.src] == BlockKind.PLANT) | (g.kind[g.dst] == BlockKind.PLANT)
    assert np.all(cls[plant] == EdgeClass.PLANT) and np.all(cls[~plant] != EdgeClass.PLANT)


def test_delay_cells_beyond_the_last_forward_read_are_predictive(paper_graph):
    """At an unactuated node every own-line cell feeds only R gains; at an actuated node the cells up
    to the largest lag an M gain reads carry the forward path."""
    g = paper_graph
    cls = classify_edges(g).edge_class
    chain = (g.kind[g.dst] == BlockKind.DELAY) & (g.kind[g.src] != BlockKind.LINK)
    for node in (1, 2):
        own = chain & (g.node[g.dst] == node) & (g.source[g.dst] == node)
        m_gains = g.blocks_of(BlockKind.GAIN, Role.M_GAIN)
        m_lags = g.lag[m_gains[(g.node[m_gains] == node) & (g.source[m_gains] == node)]]
        last_forward = int(m_lags.max(initial=-1))
        lag = g.lag[g.dst[own]]
        expected = np.where(lag <= last_forward, EdgeClass.FORWARD, EdgeClass.PREDICTIVE_IFP)
        assert np.array_equal(cls[own], expected)
        assert (node == 1) == (last_forward < 0)


def test_classes_come_from_structure_not_from_the_recorded_intent(paper_graph):
    truth = classify_edges(paper_graph).edge_class
    blank = paper_graph.rebuilt(intent=np.zeros_like(paper_graph.intent))
    result = classify_edges(blank, check=False)
    assert np.array_equal(result.edge_class, truth)
    assert result.mismatched.size == np.count_nonzero(truth != EdgeClass.FORWARD)


def test_a_wrong_intent_is_a_loud_compiler_bug_naming_the_edge(paper_graph):
    g = paper_graph
    xhat_to_delta = np.flatnonzero((g.role[g.src] == Role.XHAT) & (g.role[g.dst] == Role.DELTA))[0]
    intent = g.intent.copy()
    intent[xhat_to_delta] = EdgeClass.FORWARD
    bad = g.rebuilt(intent=intent)
    with pytest.raises(ClassificationMismatch) as info:
        classify_edges(bad)
    err = info.value
    assert isinstance(err, MesocircuitError) and isinstance(err, AssertionError)
    assert list(err.edges) == [xhat_to_delta]
    state = g.index[g.src[xhat_to_delta]]
    assert f"n{state}.xhat.out" in str(err) and f"n{state}.dhat.in" in str(err)
    assert "PREDICTIVE_IFP" in str(err)
