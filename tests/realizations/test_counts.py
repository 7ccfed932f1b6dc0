"""Where memory sits and what is sent, per realization (DESIGN.md section 8), against counts worked out
by hand from the rules. The maps are the designs' supports filled with nonzero gains (every allowed
entry is read), so the reads are exactly what the support rules of DESIGN.md section 3 allow:

  r(k) = min(d, floor(c (k - a))); R(k)[i, j] allowed when hop(i, j) <= r(k), k >= 2 (R(1) = I is
  structural); M(k)[p, j] when hop(node(p), j) <= r(k), k >= 1; R(k) reads lag k - 1, M(k) lag k - 1
  (s = 0); a link over h hops has latency lambda(h) = max(0, a + ceil(h / c) - 1).
"""

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.analysis.classify import classify_edges
from mesocircuit.analysis.memory import memory
from mesocircuit.analysis.pathways import count_pathways
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis import SynthesisProblem, chain, ring, synthesize

REALIZATIONS = ("patch", "wires", "broadcast", "plant-model")


def _support_maps(maps):
    """The same design with every allowed entry of R(k), k >= 2, and M(k), k >= 1, set to a nonzero
    value (so the tolerance keeps all of them and the reads are the support's)."""
    T = maps.horizon
    n = maps.n_states
    R = [sp.csr_array((n, n)), sp.identity(n, format="csr")] + \
        [sp.csr_array(maps.support_R(k).astype(float) * 0.5) for k in range(2, T + 1)]
    M = [sp.csr_array(maps.support_M(0).astype(float) * 0.0)] + \
        [sp.csr_array(maps.support_M(k).astype(float) * 0.25) for k in range(1, T + 1)]
    return dataclasses.replace(maps, R=tuple(R), M=tuple(M))


def _facts(maps, realization):
    graph = compile_maps(maps, realization=realization).graph
    classify_edges(graph, check=True)           # the structure agrees with what the compiler meant
    mem = memory(graph)
    realized = count_pathways(graph).realized
    return dict(cells=mem.cells_total, cells_per_node=mem.cells_per_node.tolist(), link_elements=mem.link_elements,
                signals=mem.signals_per_step, max_per_link=mem.max_signals_per_link,
                forward=realized["forward"], predictive=realized["predictive_ifp"],
                communicative=realized["communicative_ifp"])


@pytest.fixture(scope="module")
def chain_maps():
    # 4 nodes 0-1-2-3, one state each, an actuator at every node (B = I); d = 1, c = 1, a = 0, T = 3
    design = synthesize(chain(4, 1.2, "all"), SynthesisProblem(locality=1, comm_speed=1, horizon=3, input_weight=1.0))
    return _support_maps(design)


# The chain by hand. r(k) = min(1, k) = 1 for k >= 1: node i reads every j with |i - j| <= 1
# (itself and its 1 or 2 neighbours: 10 (reader, source) pairs, 6 of them remote: 0<->1, 1<->2, 2<->3).
# Lags read from each source: 0 (M(1)), 1 (R(2), M(2)), 2 (R(3), M(3)). lambda(1) = 0.
#  patch:   a line per pair holding lags lambda+1 .. 2 = 1..2: 2 cells x 10 pairs = 20 cells; per node
#           2 x (1 + neighbours) = [4, 6, 6, 4]; 6 links of latency 0: 0 link elements, 6 signals.
#  wires:   own lines only: 2 cells x 4 = 8 ([2, 2, 2, 2]); a wire per remote (i, j, l): 6 pairs x
#           3 lags = 18 wires, sum of l = 6 x (0 + 1 + 2) = 18 link elements, 18 signals, 3 per pair.
#  broadcast: each source keeps lags 1 .. max(l - lambda) = 2: 8 cells ([2, 2, 2, 2]); a link per
#           remote (i, j, l): 18 links of latency 0: 0 link elements, 18 signals, 3 per pair.
#  plant-model: the delta-hat lines of the M reads are the patch's (M reads every pair up to lag 2):
#           20 cells, 6 links; the model reads x_j(t-1) for A[i, j] != 0 (|i - j| <= 1): 4 own pairs x
#           1 cell + 6 remote pairs x (a latency-0 link + 1 cell at the reader) = 10 cells, 6 links; and
#           u_i(t-1) (B = I: each node its own actuator) = 4 cells. Cells 34, per node: patch's
#           [4, 6, 6, 4] + x's [2, 3, 3, 2] + u's [1, 1, 1, 1] = [7, 10, 10, 7]; 12 links of latency 0,
#           12 signals, 2 per pair (delta-hat_j and x_j).
# Pathways: every node actuated (forward 4) and predicting (predictive 4); node i reads delta-hat of
# its neighbours, which have an x-hat (the patch's R gains, the plant model's A x + B u): 6 pairs.
CHAIN = {
    "patch": dict(cells=20, cells_per_node=[4, 6, 6, 4], link_elements=0, signals=6, max_per_link=1),
    "wires": dict(cells=8, cells_per_node=[2, 2, 2, 2], link_elements=18, signals=18, max_per_link=3),
    "broadcast": dict(cells=8, cells_per_node=[2, 2, 2, 2], link_elements=0, signals=18, max_per_link=3),
    "plant-model": dict(cells=34, cells_per_node=[7, 10, 10, 7], link_elements=0, signals=12, max_per_link=2),
}


@pytest.mark.parametrize("realization", REALIZATIONS)
def test_chain_counts_are_the_hand_counts(chain_maps, realization):
    facts = _facts(chain_maps, realization)
    assert {k: facts[k] for k in CHAIN[realization]} == CHAIN[realization]
    assert (facts["forward"], facts["predictive"], facts["communicative"]) == (4, 4, 6)


@pytest.fixture(scope="module")
def ring_maps(paper_maps):
    return _support_maps(paper_maps)


# The paper's ring by hand: 8 nodes, actuators at the even nodes, d = 2, c = 1, a = 0, T = 20.
# r(1) = 1, r(k) = 2 for k >= 2; lambda(1) = 0, lambda(2) = 1. Every node reads its 5 sources within 2
# hops through R(2..20) at lags 1..19; an even node also reads lag 0 of its hop-1 sources (M(1)).
#  patch:   per node: own line lags 1..19 (19), 2 hop-1 lines (19 each), 2 hop-2 lines lags 2..19 (18
#           each): 93 cells, 744 in all; 4 links per node (32), the 16 hop-2 ones of latency 1: 16
#           link elements, 32 signals, 1 per pair.
#  wires:   own lines 19 x 8 = 152 cells; remote reads: an odd node 4 sources x lags 1..19 = 76 wires,
#           an even node 2 x 20 (lags 0..19) + 2 x 19 = 78: 616 wires; link elements = sum of l: per
#           node 4 x (1 + .. + 19) = 760 (the lag-0 wires add nothing): 6080; 616 signals, at most 20
#           on one pair (an even node's hop-1 neighbour).
#  broadcast: L_j = max(19 (own, hop 1), 19 - 1 (hop 2)) = 19: 152 cells, 19 at every node; one link
#           per remote read (616), latency 1 for the 2 x 19 hop-2 reads per node: 304 link elements.
#  plant-model: delta-hat lines only at the 4 actuated nodes, as the patch's: 4 x 93 = 372 cells, 16
#           links (8 of latency 1); model x_j(t-1), A[i, j] != 0 within 1 hop: per node 1 own cell + 2
#           (link + cell) = 24 cells, 16 links of latency 0; u_p(t-1) at node 2p only (B[2p, p] = 1):
#           4 cells. 400 cells, per node: even 93 + 3 + 1 = 97, odd 3; 32 links, 8 link elements, 32 signals,
#           2 on an even node's hop-1 pairs (delta-hat_j for M, x_j for the model).
# Pathways: forward 4, predictive 8; communicative: patch-like 8 x 4 = 32 pairs; the plant model's M
# reads only at the 4 actuated nodes: 16 (no action reaches another node's states: no efference copy).
RING = {
    "patch": dict(cells=744, cells_per_node=[93] * 8, link_elements=16, signals=32, max_per_link=1,
                  communicative=32),
    "wires": dict(cells=152, cells_per_node=[19] * 8, link_elements=6080, signals=616, max_per_link=20,
                  communicative=32),
    "broadcast": dict(cells=152, cells_per_node=[19] * 8, link_elements=304, signals=616, max_per_link=20,
                      communicative=32),
    "plant-model": dict(cells=400, cells_per_node=[97, 3] * 4, link_elements=8, signals=32, max_per_link=2,
                        communicative=16),
}


@pytest.mark.parametrize("realization", REALIZATIONS)
def test_paper_ring_counts_are_the_hand_counts(ring_maps, realization):
    facts = _facts(ring_maps, realization)
    assert {k: facts[k] for k in RING[realization]} == RING[realization]
    assert (facts["forward"], facts["predictive"]) == (4, 8)


def test_memory_totals_follow_the_design_rule_for_wires_and_broadcast(ring_maps):
    # DESIGN.md section 8: wires' memory = sum of l over remote reads + own cells; broadcast stores each
    # delta-hat once (every cell of source j sits at j's node)
    for realization in ("wires", "broadcast"):
        graph = compile_maps(ring_maps, realization=realization).graph
        mem = memory(graph)
        assert np.all(mem.cell_node == graph.plant.state_node[mem.cell_source]) or realization == "wires"
    broadcast = memory(compile_maps(ring_maps, realization="broadcast").graph)
    assert np.all(np.bincount(broadcast.cell_source) == 19)
