"""The compiler lowers solved maps to exactly the blocks and edges their supports imply."""

import dataclasses

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.realizations.compile import DEFAULT_TOL, compile_maps
from mesocircuit.core.errors import GraphError, InputError
from mesocircuit.graph import BlockKind, EdgeClass, Role
from mesocircuit.synthesis import SynthesisProblem, grid, ring, synthesize

from _tolerance import maps_tol


def _kept_entries(maps, tol):
    """(matrix, k, row, col) of every gain above tol, counted straight from the maps."""
    entries = []
    for k in range(2, maps.horizon + 1):
        r = sp.coo_array(maps.R[k])
        entries += [(0, k, i, j, v) for i, j, v in zip(r.row, r.col, r.data)]
    for k in range(1, maps.horizon + 1):
        m = sp.coo_array(maps.M[k])
        entries += [(1, k, p, j, v) for p, j, v in zip(m.row, m.col, m.data)]
    top = max(abs(e[4]) for e in entries)
    return [e[:4] for e in entries if abs(e[4]) > tol * top]


def test_paper_ring_has_exactly_the_blocks_and_edges_its_supports_imply(paper_maps):
    compiled = compile_maps(paper_maps)
    g = compiled.graph
    plant = paper_maps.plant
    hop = dict(nx.all_pairs_shortest_path_length(plant.topology))
    entries = _kept_entries(paper_maps, DEFAULT_TOL)
    reads = {}  # (reader node, source state) -> lags read
    for which, k, row, col in entries:
        reader = plant.state_node[row] if which == 0 else plant.actuator_node[row]
        reads.setdefault((reader, col), []).append(k - 1)
    # c = 1, a = 0: latency max(0, ceil(h) - 1)
    latency = {pair: max(0, hop[pair[0]][plant.state_node[pair[1]]] - 1) for pair in reads}
    cells = sum(max(lags) - latency[pair] for pair, lags in reads.items())
    links = sum(1 for (v, j) in reads if v != plant.state_node[j])
    r_rows = {row for which, _, row, _ in entries if which == 0}
    m_rows = {row for which, _, row, _ in entries if which == 1}
    n, gains = plant.n_states, len(entries)

    counts = np.bincount(g.kind, minlength=len(BlockKind))
    assert counts[BlockKind.PLANT] == 1
    assert counts[BlockKind.SENSOR] == n
    assert counts[BlockKind.GAIN] == gains
    assert counts[BlockKind.DELAY] == cells
    assert counts[BlockKind.LINK] == links
    assert counts[BlockKind.ACTUATOR] == len(m_rows)
    assert counts[BlockKind.SUMMER] == n + len(r_rows) + len(m_rows)  # delta-hat, x-hat, u
    expected_edges = (n + n                    # plant -> sensor, sensor -> delta-hat
                      + len(r_rows)            # x-hat -> delta-hat (-)
                      + links + cells          # delta-hat -> link, chain into every cell
                      + 2 * gains              # tap -> gain -> summer
                      + 2 * len(m_rows))       # u summer -> actuator -> plant
    assert g.n_edges == expected_edges
    assert compiled.gains_kept == gains


def test_every_gain_reads_a_lag_its_link_can_deliver(paper_maps):
    g = compile_maps(paper_maps).graph
    gains = g.blocks_of(BlockKind.GAIN)
    links = g.blocks_of(BlockKind.LINK)
    # with c = 1, a = 0 one-hop links are wires and two-hop links delay one step
    assert set(g.value[links].astype(int)) == {0, 1}
    assert np.all(g.lag[gains] == g.k[gains] - 1)


def test_delta_hat_summer_subtracts_the_prediction(paper_maps):
    g = compile_maps(paper_maps).graph
    delta = g.blocks_of(BlockKind.SUMMER, Role.DELTA)
    into = np.isin(g.dst, delta)
    from_sensor = into & (g.kind[g.src] == BlockKind.SENSOR)
    from_xhat = into & (g.role[g.src] == Role.XHAT)
    assert np.all(g.sign[from_sensor] == 1) and np.count_nonzero(from_sensor) == delta.size
    assert np.all(g.sign[from_xhat] == -1)
    assert np.all(g.intent[from_xhat] == EdgeClass.PREDICTIVE_IFP)


def test_dropping_gains_reports_count_and_price(paper_maps):
    exact = compile_maps(paper_maps, tol=0.0)
    coarse = compile_maps(paper_maps, tol=1e-2)
    # tol = 0 keeps every nonzero gain; what it drops are the support entries the solver left at exactly 0
    stored = sum(int(np.count_nonzero(m.data)) for m in paper_maps.R[2:] + paper_maps.M[1:])
    assert exact.gains_kept == stored
    assert exact.realization_error <= maps_tol(paper_maps)
    assert coarse.gains_dropped > compile_maps(paper_maps).gains_dropped
    assert coarse.gains_kept + coarse.gains_dropped == exact.gains_kept + exact.gains_dropped
    # the price of a coarse tolerance is visible, and bounded by what was dropped
    assert coarse.realization_error > 1e-6


def test_lqr_is_static_gains_with_a_link_per_cross_node_gain():
    maps = synthesize(ring(), SynthesisProblem(method="lqr", horizon=10))
    g = compile_maps(maps).graph
    counts = np.bincount(g.kind, minlength=len(BlockKind))
    assert counts[BlockKind.DELAY] == 0
    K = maps.K
    cross = sum(1 for p in range(K.shape[0]) for j in range(K.shape[1])
                if abs(K[p, j]) > DEFAULT_TOL * np.abs(K).max() and maps.plant.actuator_node[p] != j)
    assert counts[BlockKind.LINK] == cross
    assert np.all(g.value[g.blocks_of(BlockKind.LINK)] == 0)


def test_mdesign_senses_disturbances_and_has_only_forward_edges():
    maps = synthesize(ring(), SynthesisProblem(method="mdesign", locality=2, comm_speed=1, horizon=8))
    g = compile_maps(maps).graph
    assert np.count_nonzero(g.kind == BlockKind.DIST_SENSOR) == 8
    assert np.count_nonzero(g.kind == BlockKind.SENSOR) == 0
    controller = g.intent != EdgeClass.PLANT
    assert np.all(g.intent[controller] == EdgeClass.FORWARD)


def test_nan_gain_is_refused_with_its_location(paper_maps):
    bad = paper_maps.M[3].copy()
    bad.data[0] = np.nan
    maps = dataclasses.replace(paper_maps, M=paper_maps.M[:3] + (bad,) + paper_maps.M[4:])
    with pytest.raises(InputError, match=r"M\(3\) contains NaN"):
        compile_maps(maps)


def test_inconsistent_shapes_are_refused(paper_maps):
    maps = dataclasses.replace(paper_maps, M=paper_maps.M[:-1])
    with pytest.raises(InputError, match="spectral elements"):
        compile_maps(maps)
    wrong = sp.csr_array((3, 8))
    maps = dataclasses.replace(paper_maps, R=(wrong,) + paper_maps.R[1:])
    with pytest.raises(InputError, match=r"R\(0\) has shape \(3, 8\)"):
        compile_maps(maps)


def test_maps_that_read_too_early_are_refused(paper_maps):
    # R(2)[0, 2] reads node 2 at lag 1, but a 2-hop link (c = 1/2) needs 3 steps
    slow = dataclasses.replace(paper_maps, problem=paper_maps.problem.replace(comm_speed=0.5))
    with pytest.raises(GraphError, match="delivers it only after"):
        compile_maps(slow)


def test_bad_tolerance_is_refused(paper_maps):
    with pytest.raises(InputError, match="tol"):
        compile_maps(paper_maps, tol=-1)


def test_links_from_nodes_without_prediction_carry_forward_information(paper_maps):
    """With no x-hat at a source, delta-hat_j = x_j is sensed data: its links are forward paths."""
    from mesocircuit.analysis import classify_edges

    zero = sp.csr_array(paper_maps.R[2].shape)
    maps = dataclasses.replace(paper_maps, R=paper_maps.R[:2] + (zero,) * (len(paper_maps.R) - 2))
    g = compile_maps(maps).graph
    links = g.blocks_of(BlockKind.LINK)
    assert links.size > 0
    touching = np.isin(g.src, links) | np.isin(g.dst, links)
    assert np.all(g.intent[touching] == EdgeClass.FORWARD)
    # the structural classification agrees (it raises on any mismatch)
    assert classify_edges(g).counts["COMMUNICATIVE_IFP"] == 0


@pytest.mark.parametrize("plant,problem", [
    (ring(8), SynthesisProblem(locality=2, comm_speed=1, horizon=20)),
    (ring(8), SynthesisProblem(method="mdesign", locality=2, comm_speed=1, horizon=12)),
    (ring(8), SynthesisProblem(method="lqr", horizon=12)),
    # a grid: without pruning its responses fill the network with round-off of round-off
    (grid(6, 6, actuated="all", jitter=0.1), SynthesisProblem(locality=2, comm_speed=1, horizon=20)),
], ids=["sls", "mdesign", "lqr", "grid"])
def test_the_price_of_the_tolerance_is_what_the_executed_graph_shows(plant, problem):
    # the price is computed on the maps (impulse rows, in blocks, round-off of round-off pruned);
    # executing the compiled graph one impulse at a time measures the same error independently
    from mesocircuit.analysis import check_realization

    maps = synthesize(plant, problem)
    priced = 0
    for tol in (1e-6, 1e-3, 1e-2, 0.2):
        compiled = compile_maps(maps, tol=tol)
        executed = check_realization(compiled.graph, maps, grouping="none").max_error
        assert compiled.realization_error == pytest.approx(executed, rel=1e-6, abs=maps_tol(maps))
        priced += compiled.gains_dropped > 0 and compiled.realization_error > maps_tol(maps)
    assert priced >= 1       # some tolerance dropped gains and cost a visible error


def test_the_price_does_not_depend_on_the_block_of_impulses():
    from mesocircuit.realizations import response as realization_response

    maps = synthesize(ring(12, jitter=0.2, seed=1), SynthesisProblem(locality=2, comm_speed=1, horizon=10))
    A, B = maps.plant.A, maps.plant.B
    whole = next(realization_response(A, B, "sls", maps.R, maps.M, 10, chunk=10**6))
    rows = list(realization_response(A, B, "sls", maps.R, maps.M, 10, chunk=5))
    assert [(j0, j1) for j0, j1, _, _ in rows] == [(0, 5), (5, 10), (10, 12)]
    for k in range(11):
        stacked = sp.vstack([X[k] for _, _, X, _ in rows], format="csr")
        assert abs(stacked - whole[2][k]).sum() == 0.0
    # rows are impulses: x(k) for w(0) = e_j is R(k) e_j (up to round-off)
    for k in range(1, 11):
        assert abs(whole[2][k] - sp.csr_array(maps.R[k].T)).max() <= maps_tol(maps)
