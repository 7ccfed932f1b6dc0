"""Pathway counts at the paper's granularity: m forward paths, n predictive IFPs, sum_i n_i
communicative IFPs (DESIGN.md sections 1 and 5)."""

import dataclasses
import math

import numpy as np
import scipy.sparse as sp

from mesocircuit.analysis import count_pathways
from mesocircuit.realizations.compile import compile_maps


def _neighbour_maps(maps):
    """R(k), M(k) (k >= 1) in which every node reads exactly itself and its two ring neighbours."""
    plant = maps.plant
    n, m, T = plant.n_states, plant.n_inputs, maps.horizon
    ring_adj = sp.csr_array(np.eye(n) + np.roll(np.eye(n), 1, axis=1) + np.roll(np.eye(n), -1, axis=1))
    rows = plant.actuator_node
    R = [sp.csr_array((n, n)), sp.identity(n, format="csr")]
    M = [sp.csr_array((m, n))]
    for k in range(2, T + 1):
        R.append(sp.csr_array(ring_adj * 0.5 ** k))
    for k in range(1, T + 1):
        M.append(sp.csr_array(ring_adj[rows] * -(0.5 ** k)))
    return dataclasses.replace(maps, R=tuple(R), M=tuple(M))


def test_two_neighbour_ring_has_4_forward_8_predictive_16_communicative(paper_maps):
    """The paper's count for its ring with n_i = 2: 4 forward paths, 8 predictive and 16
    communicative IFPs, i.e. 24 IFPs, six per forward path."""
    maps = _neighbour_maps(paper_maps)
    counts = count_pathways(compile_maps(maps).graph, maps)
    assert counts.realized == {"forward": 4, "predictive_ifp": 8, "communicative_ifp": 16}
    assert counts.ratio["realized"] == 6.0
    assert counts.realized["predictive_ifp"] == 2 * counts.realized["forward"]
    assert counts.links["realized"] == 16


def test_solved_paper_ring_allows_4_forward_8_predictive_32_communicative(paper_graph, paper_maps):
    counts = count_pathways(paper_graph, paper_maps)
    # d = 2: every node may read the 4 others within two hops
    assert counts.allowed == {"forward": 4, "predictive_ifp": 8, "communicative_ifp": 32}
    assert counts.ratio["allowed"] == 10.0
    # the solver uses the whole support at the compiler's tolerance
    assert counts.realized == counts.allowed


def test_realized_counts_drop_with_the_gains_the_tolerance_drops(paper_maps):
    """A tolerance high enough to drop all two-hop gains leaves only the one-hop neighbours."""
    loose = count_pathways(compile_maps(paper_maps, tol=0.2).graph, paper_maps)
    tight = count_pathways(compile_maps(paper_maps).graph, paper_maps)
    assert loose.allowed == tight.allowed
    assert loose.realized["communicative_ifp"] < tight.realized["communicative_ifp"]
    assert loose.realized["forward"] == 4


def test_lqr_and_mdesign_have_forward_paths_only(mdesign_compiled, lqr_compiled):
    for compiled, links in ((mdesign_compiled, 4 * 4), (lqr_compiled, 4 * 7)):
        counts = count_pathways(compiled.graph, compiled.maps)
        for which in (counts.allowed, counts.realized):
            assert which == {"forward": 4, "predictive_ifp": 0, "communicative_ifp": 0}
        # M-Design actuators read w within two hops; LQR's dense K reads every other node's x
        assert counts.links == {"allowed": links, "realized": links}
        assert counts.ratio == {"allowed": 0.0, "realized": 0.0}


def test_ratio_is_infinite_without_forward_paths(paper_maps):
    maps = _neighbour_maps(paper_maps)
    no_m = dataclasses.replace(maps, M=tuple(sp.csr_array(mm.shape) for mm in maps.M))
    counts = count_pathways(compile_maps(no_m).graph, no_m)
    assert counts.realized["forward"] == 0 and counts.realized["predictive_ifp"] == 8
    assert math.isinf(counts.ratio["realized"])


def test_without_maps_the_allowed_counts_are_unavailable(paper_compiled):
    alone = count_pathways(paper_compiled.graph)
    assert alone.allowed is None and alone.ratio["allowed"] is None and alone.links["allowed"] is None
    assert alone.realized == count_pathways(paper_compiled.graph, paper_compiled.maps).realized
