"""Causality: no algebraic loop in the compiled controller, and no gain reading information its link
has not delivered yet; both reported port by port / pair by pair when a graph is edited wrongly."""

import numpy as np

from mesocircuit.analysis import check_causality
from mesocircuit.graph import BlockKind, EdgeClass, Role


def _summer(graph, role, state):
    blocks = graph.blocks_of(BlockKind.SUMMER, role)
    return int(blocks[graph.index[blocks] == state][0])


def test_the_compiled_paper_ring_is_causal(paper_graph, mdesign_graph, lqr_graph):
    for graph in (paper_graph, mdesign_graph, lqr_graph):
        report = check_causality(graph)
        assert report.ok
        assert report.loops == () and report.unavailable == () and report.lag_mismatch == ()
        assert report.violations == []


def test_an_r1_gain_at_lag_0_closes_an_algebraic_loop_named_port_by_port(paper_graph):
    g, i = paper_graph, 3
    b = g.thaw()
    delta, xhat = _summer(g, Role.DELTA, i), _summer(g, Role.XHAT, i)
    gain = b.add_block(BlockKind.GAIN, i, role=Role.R_GAIN, value=0.5, index=i, source=i, k=1, lag=0)
    b.connect(delta, gain, intent=EdgeClass.PREDICTIVE_IFP)
    b.connect(gain, xhat, intent=EdgeClass.PREDICTIVE_IFP)
    report = check_causality(b.build())
    assert not report.ok and report.n_loops == 1
    loop = report.loops[0]
    assert loop.nodes == (3,)
    assert set(loop.blocks) == {delta, gain, xhat}
    ports = " -> ".join(loop.ports)
    assert "n3.dhat.out -> n3.R(1)[3,3].in0 -> n3.R(1)[3,3].out -> n3.xhat.in" in ports
    assert "n3.xhat.out -> n3.dhat.in1" in ports
    assert "drop R(1)" in loop.advice and "zR - I" in loop.advice
    assert "algebraic loop" in report.violations[0]


def test_a_latency_2_link_feeding_a_lag_1_gain_is_unavailable_information(paper_graph):
    g, reader, source = paper_graph, 3, 1
    b = g.thaw()
    gain = _add_linked_r_gain(b, g, reader, source, latency=2.0, k=2, lag=1)
    report = check_causality(b.build())
    assert not report.ok and report.n_loops == 0
    (bad,) = report.unavailable
    assert (bad.source_node, bad.reader_node, bad.lag, bad.latency) == (1, 3, 1, 2)
    assert bad.gain == gain
    assert "lag 1" in report.violations[0] and "latency 2" in report.violations[0]


def _add_linked_r_gain(b, g, reader, source, latency, k, lag):
    """A hand-made R gain (value 0.5) at `reader` on `source`'s delta-hat through one link of
    `latency`, into the reader's x-hat: source delta-hat -> link -> gain -> reader x-hat. Returns the gain."""
    link = b.add_block(BlockKind.LINK, reader, role=Role.LINK, value=latency, source=source)
    gain = b.add_block(BlockKind.GAIN, reader, role=Role.R_GAIN, value=0.5, index=reader, source=source,
                       k=k, lag=lag)
    b.connect(_summer(g, Role.DELTA, source), link, intent=EdgeClass.COMMUNICATIVE_IFP)
    b.connect(link, gain, intent=EdgeClass.COMMUNICATIVE_IFP)
    b.connect(gain, _summer(g, Role.XHAT, reader), intent=EdgeClass.PREDICTIVE_IFP)
    return gain


def _wrong_tap(g):
    """The paper ring plus one gain at node 3 that records lag 5 but is wired to the lag-2 cell of
    its line: (causality report, that gain's block id)."""
    cells = g.blocks_of(BlockKind.DELAY)
    cell = int(cells[(g.node[cells] == 3) & (g.source[cells] == 3) & (g.lag[cells] == 2)][0])
    b = g.thaw()
    gain = b.add_block(BlockKind.GAIN, 3, role=Role.R_GAIN, value=0.1, index=3, source=3, k=6, lag=5)
    b.connect(cell, gain, intent=EdgeClass.PREDICTIVE_IFP)
    b.connect(gain, _summer(g, Role.XHAT, 3), intent=EdgeClass.PREDICTIVE_IFP)
    return check_causality(b.build()), gain


def test_a_gain_wired_to_the_wrong_tap_is_a_lag_mismatch(paper_graph):
    """A gain that records lag 5 but is wired to the lag-2 cell of its line."""
    report, gain = _wrong_tap(paper_graph)
    assert not report.ok and report.unavailable == ()
    (bad,) = report.lag_mismatch
    assert (bad.gain, bad.lag, bad.structural) == (gain, 5, 2)


def test_loops_are_found_in_a_large_graph_without_listing_them_all(paper_graph):
    g = paper_graph
    b = g.thaw()
    for i in range(8):
        gain = b.add_block(BlockKind.GAIN, i, role=Role.R_GAIN, value=0.5, index=i, source=i, k=1, lag=0)
        b.connect(_summer(g, Role.DELTA, i), gain)
        b.connect(gain, _summer(g, Role.XHAT, i))
    report = check_causality(b.build(), max_loops=3)
    assert report.n_loops == 8 and len(report.loops) == 3
    assert sorted(n for loop in report.loops for n in loop.nodes) == [0, 1, 2]
    assert np.all([loop.component_size == 6 for loop in report.loops])


def test_a_loop_through_latency_0_links_is_blamed_on_the_links(paper_graph):
    """delta-hat_1 -> link (latency 0) -> lag-0 gain at node 3 -> x-hat_3 -> delta-hat_3 -> link -> ... -> node 1."""
    g = paper_graph
    b = g.thaw()
    for reader, source in ((3, 1), (1, 3)):
        _add_linked_r_gain(b, g, reader, source, latency=0.0, k=1, lag=0)
    report = check_causality(b.build())
    (loop,) = report.loops
    assert loop.nodes == (1, 3)
    assert "latency 0" in loop.advice and "link" in loop.advice and "drop" not in loop.advice


def test_an_r2_gain_wired_without_its_delay_is_a_wrong_wire(paper_graph):
    g, i = paper_graph, 3
    b = g.thaw()
    gain = b.add_block(BlockKind.GAIN, i, role=Role.R_GAIN, value=0.5, index=i, source=i, k=2, lag=1)
    b.connect(_summer(g, Role.DELTA, i), gain, intent=EdgeClass.PREDICTIVE_IFP)
    b.connect(gain, _summer(g, Role.XHAT, i), intent=EdgeClass.PREDICTIVE_IFP)
    report = check_causality(b.build())
    (loop,) = report.loops
    assert loop.advice.startswith("wrong wire") and "lag-1 cell" in loop.advice and "R(1)" not in loop.advice
    assert report.n_lag_mismatch == 1   # the same gain, also listed as reading the wrong lag


def test_a_loop_of_bare_wires_is_a_wrong_wire(paper_graph):
    g, i = paper_graph, 3
    b = g.thaw()
    b.connect(_summer(g, Role.DELTA, i), _summer(g, Role.XHAT, i))
    (loop,) = check_causality(b.build()).loops
    assert loop.advice.startswith("wrong wire: the loop holds no gain")


def test_the_summary_counts_every_kind_of_violation(paper_graph):
    report, _ = _wrong_tap(paper_graph)
    assert report.summary() == "VIOLATED (0 algebraic loop(s), 0 unavailable read(s), 1 lag mismatch(es))"
    assert report.n_violations == len(report.violations) == 1
    assert check_causality(paper_graph).summary().startswith("ok")
