"""Memory: node i holds delta-hat_j from lag lambda_ij + 1 up to the largest lag it reads
(DESIGN.md section 5); links add their latency; each delta-hat_j is stored at every node that reads it."""

import networkx as nx
import numpy as np
import scipy.sparse as sp

from mesocircuit.analysis import memory, memory_patch
from mesocircuit.realizations.compile import DEFAULT_TOL


def _cells_from_maps(maps, tol=DEFAULT_TOL):
    """Cells per node counted straight from the kept gains and hop distances (c = 1, a = 0)."""
    plant = maps.plant
    hop = dict(nx.all_pairs_shortest_path_length(plant.topology))
    reads = []   # (reader node, source state, lag, value)
    for k in range(2, maps.horizon + 1):
        r = sp.coo_array(maps.R[k])
        reads += [(plant.state_node[i], j, k - 1, v) for i, j, v in zip(r.row, r.col, r.data)]
    for k in range(1, maps.horizon + 1):
        mm = sp.coo_array(maps.M[k])
        reads += [(plant.actuator_node[p], j, k - 1, v) for p, j, v in zip(mm.row, mm.col, mm.data)]
    top = max(abs(r[3]) for r in reads)
    max_lag = {}
    for node, j, lag, v in reads:
        if abs(v) > tol * top:
            max_lag[node, j] = max(max_lag.get((node, j), -1), lag)
    cells = np.zeros(plant.n_nodes, dtype=int)
    for (node, j), lag in max_lag.items():
        latency = max(0, hop[node][plant.state_node[j]] - 1)
        cells[node] += max(0, lag - latency)
    return cells, max_lag


def test_cells_per_node_match_the_count_from_maps_and_hop_distances(paper_maps, paper_graph):
    report = memory(paper_graph)
    cells, _ = _cells_from_maps(paper_maps)
    assert np.array_equal(report.cells_per_node, cells)
    assert report.cells_total == cells.sum()
    # one-hop links are wires (latency 0), two-hop links hold one element each; 8 nodes x 2
    assert report.link_elements == 16
    assert report.total == report.cells_total + report.link_elements


def test_memory_patch_has_a_triangular_front(paper_maps, paper_graph):
    """Node 3 holds its own delta-hat from lag 1, its neighbours' (latency 0) from lag 1 and the
    two-hop ones' (latency 1) from lag 2: the value at lag = latency arrives this step."""
    _, max_lag = _cells_from_maps(paper_maps)
    patch = memory_patch(paper_graph, 3)
    assert list(patch.sources) == [1, 2, 3, 4, 5]
    assert list(patch.latency) == [1, 0, 0, 0, 1]
    for row, j in enumerate(patch.sources):
        first = patch.latency[row] + 1
        last = max_lag[3, j]
        assert not patch.held[row, :first].any()
        assert patch.held[row, first:last + 1].all()
        assert not patch.held[row, last + 1:].any()
    assert patch.held.sum() == memory(paper_graph).cells_per_node[3]


def test_every_delta_hat_is_stored_at_the_five_nodes_within_two_hops(paper_graph):
    assert list(memory(paper_graph).redundancy) == [5] * 8


def test_lqr_needs_no_memory_and_mdesign_remembers_disturbances(lqr_graph, mdesign_graph):
    lqr = memory(lqr_graph)
    assert lqr.total == 0 and lqr.cells_total == 0
    md = memory(mdesign_graph)
    assert md.cells_total > 0
    # only actuated nodes remember anything: M-Design has no predictive loop at unactuated nodes
    assert np.all(md.cells_per_node[1::2] == 0) and np.all(md.cells_per_node[0::2] > 0)
