"""Health of the implemented loop from the structure: rho(Delta_T)^(1/T) (0 for FIR), rho(A + BK) for
LQR, the plant's radius for M-Design; cross-checked against the expanded one-step map the executor runs."""

import numpy as np
import pytest
import scipy.sparse as sp

from mesocircuit.analysis.health import implementation_health, numerical_health
from mesocircuit.linalg import companion as companion_module, spectral as spectral_module
from mesocircuit.linalg.spectral import spectral_radius_of
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.core.errors import InfeasibleError
from mesocircuit.graph import BlockKind, lower, simulate
from _growth import executed_growth
from mesocircuit.synthesis import SynthesisProblem, chain, ring, synthesize
from mesocircuit.synthesis.controllability import uncontrollable_modes


def _expanded_radius(graph) -> float:
    """The cross-check: largest |eigenvalue| of the n_z-dimensional one-step map the executor runs."""
    return float(np.abs(np.linalg.eigvals(lower(graph).Phi.toarray())).max())


def test_fir_designs_have_spectral_radius_exactly_zero():
    for n in (8, 32):
        maps = synthesize(ring(n, actuated="all"), SynthesisProblem(method="sls", locality=2, comm_speed=1,
                                                                  horizon=10, fir=True, input_weight=1.0))
        health = implementation_health(maps)
        assert health.spectral_radius == 0.0 and health.bounds == (0.0, 0.0)
        assert health.exact and health.stable and not health.truncated and health.residual_norm == 0.0
        assert "FIR" in health.note


def test_paper_ring_radius_is_its_uncontrollable_mode(paper_maps, paper_graph):
    health = implementation_health(paper_maps)
    mode = max(abs(lam) for lam in uncontrollable_modes(paper_maps.plant))
    assert health.spectral_radius == pytest.approx(mode, abs=1e-6)
    assert f"{health.spectral_radius:.4f}" == f"{mode:.4f}"
    assert health.exact and health.stable and health.truncated and health.warning is None
    assert health.delta_radius == pytest.approx(mode ** paper_maps.horizon, rel=1e-6)
    assert health.residual_norm == pytest.approx(paper_maps.residual_norm) and health.residual_norm > 0
    assert health.residual_norm_kind == "frobenius"
    # the compiled graph dropped gains (tol 1e-10): its loop is not exactly the design's, but its
    # radius is still the uncontrollable mode's (an eigenvalue of A that no controller moves)
    implemented = numerical_health(paper_graph, paper_maps)
    assert implemented.spectral_radius == pytest.approx(mode, rel=1e-9) and implemented.stable
    assert "violate feasibility" in implemented.note


def test_with_every_gain_kept_the_graph_health_is_the_designs_bit_for_bit(paper_maps):
    # tol 0 keeps every gain: the D_k, k < T, are the design's own round-off and count as zero, so the
    # radius is computed as rho(Delta_T)^(1/T), exactly as from the maps
    graph = compile_maps(paper_maps, tol=0.0).graph
    implemented, designed = numerical_health(graph, paper_maps), implementation_health(paper_maps)
    # tol 0 drops only the support entries the solver left at exactly 0 (they are counted, not gains)
    assert int(np.count_nonzero(graph.kind == BlockKind.GAIN)) == sum(int(np.count_nonzero(m.data))
                                                                  for m in paper_maps.R[2:] + paper_maps.M[1:])
    assert implemented.spectral_radius == designed.spectral_radius
    assert implemented.delta_radius == designed.delta_radius and implemented.bounds == designed.bounds
    assert implemented.note.startswith("rho(Delta_T)^(1/20)")


def _random_designs(count, seed=7):
    rng = np.random.default_rng(seed)
    while count:
        n = int(rng.integers(4, 8))
        build = ring if rng.random() < 0.5 else chain
        actuated = sorted(rng.choice(n, size=int(rng.integers(1, n + 1)), replace=False).tolist())
        problem = SynthesisProblem(locality=int(rng.integers(1, 4)), comm_speed=[1, 2, None][int(rng.integers(3))],
                                   horizon=int(rng.integers(2, 7)))
        try:
            maps = synthesize(build(n, float(rng.uniform(0.5, 1.6)), actuated), problem)
        except InfeasibleError:
            continue
        count -= 1
        yield maps


def test_structural_radius_equals_the_expanded_maps_on_random_truncated_designs():
    compared = 0
    for maps in _random_designs(20):
        health = implementation_health(maps)
        assert health.exact and health.truncated
        if health.delta_radius < 1e-8:
            # nearly FIR: the expanded map's eigenvalues are round-off^(1/T) there (the reason for this pass)
            continue
        expanded = _expanded_radius(compile_maps(maps).graph)
        assert health.spectral_radius == pytest.approx(expanded, abs=1e-6)
        assert health.stable == (expanded < 1)
        compared += 1
    assert compared >= 12


def test_too_short_a_horizon_gives_an_unstable_implementation_and_a_warning():
    maps = synthesize(ring(), SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=2))
    health = implementation_health(maps)
    assert health.delta_radius > 1 and health.stable is False and health.spectral_radius > 1
    assert "NOT internally stable" in health.warning and "lengthen the horizon" in health.warning
    # and it really diverges when run
    graph = compile_maps(maps).graph
    w = np.random.default_rng(0).normal(size=(200, 8)) * 1e-3
    assert np.abs(simulate(graph, w).x_final).max() > 1e3


def test_lqr_health_is_the_radius_of_a_plus_bk(lqr_compiled):
    lqr_graph, maps = lqr_compiled.graph, lqr_compiled.maps
    health = implementation_health(maps)
    closed = maps.plant.dense_A() + maps.plant.dense_B() @ maps.K
    assert health.spectral_radius == pytest.approx(float(np.abs(np.linalg.eigvals(closed)).max()), abs=1e-12)
    assert health.stable and health.residual_norm is None and health.delta_radius is None
    assert health.spectral_radius == pytest.approx(_expanded_radius(lqr_graph), abs=1e-9)


def test_mdesign_realization_feeds_forward_and_is_flagged(mdesign_compiled):
    maps = mdesign_compiled.maps
    health = implementation_health(maps)
    plant_radius = float(np.abs(np.linalg.eigvals(maps.plant.dense_A())).max())
    assert health.stable is False and health.spectral_radius == pytest.approx(plant_radius)
    assert "M-Design" in health.warning


def test_the_sparse_path_brackets_the_dense_value(paper_maps, monkeypatch):
    """Large Delta_T: the bracket from powers and traces contains the exact radius and gives the verdict."""
    dense = spectral_radius_of(paper_maps.residual)
    big = synthesize(ring(128), paper_maps.problem)
    exact = spectral_radius_of(big.residual)
    monkeypatch.setattr(spectral_module, "DENSE_LIMIT", 16)
    bracket = spectral_radius_of(big.residual)
    assert "bracket" in bracket.note and "dense" not in bracket.note
    assert bracket.lower <= exact.value * (1 + 1e-9) and exact.value <= bracket.upper * (1 + 1e-9)
    assert bracket.value == pytest.approx(exact.value, rel=1e-6)
    assert implementation_health(big).stable  # verdict from the upper bound
    assert dense.value == pytest.approx(exact.value, rel=1e-9)  # translation invariance along the ring


def test_strongly_connected_blocks_decouple_exactly():
    rng = np.random.default_rng(3)
    blocks = [rng.normal(size=(40, 40)) / 20 for _ in range(30)]
    mat = sp.block_diag(blocks, format="csr")
    mat = mat + sp.eye(1200, k=40, format="csr") * 0.5   # couplings between blocks in one direction only
    result = spectral_radius_of(mat)
    expected = max(np.abs(np.linalg.eigvals(b)).max() for b in blocks)
    assert result.exact and "30 strongly connected blocks" in result.note
    assert result.value == pytest.approx(expected, rel=1e-12)


def test_a_verdict_exists_at_one_hundred_thousand_nodes():
    """Tridiagonal Toeplitz (one block of 10^5): rho = a + 2 b cos(pi / (n + 1)), known in closed form."""
    n, a, b = 100_000, 0.3, 0.3
    mat = sp.diags([np.full(n - 1, b), np.full(n, a), np.full(n - 1, b)], [-1, 0, 1], format="csr")
    result = spectral_radius_of(mat)
    rho = a + 2 * b * np.cos(np.pi / (n + 1))
    assert result.lower <= rho <= result.upper and result.upper < 1
    assert result.value == pytest.approx(rho, rel=1e-6)


def test_without_maps_the_health_is_the_same_it_comes_from_the_graphs_gains(paper_compiled):
    health = numerical_health(paper_compiled.graph)
    assert health == numerical_health(paper_compiled.graph, paper_compiled.maps)
    # ||Delta_T|| of the kept R(T), M(T): the design's, less what the dropped gains (<= 1e-10 of the
    # largest) contributed
    assert health.residual_norm == pytest.approx(paper_compiled.maps.residual_norm, rel=1e-5)
    assert health.truncated and health.stable


def test_a_graph_read_from_json_still_gets_a_health_verdict(lqr_compiled, tmp_path):
    from mesocircuit.graph.export_json import read_graph_json, write_graph_json

    write_graph_json(lqr_compiled.graph, tmp_path / "g.json")
    health = numerical_health(read_graph_json(tmp_path / "g.json"))
    assert health.spectral_radius == pytest.approx(implementation_health(lqr_compiled.maps).spectral_radius,
                                                   rel=1e-9)


def test_a_graph_without_provenance_reports_method_and_truncation_as_unknown(paper_graph):
    
    from mesocircuit.graph import Provenance

    bare = paper_graph.rebuilt(provenance=Provenance())
    health = numerical_health(bare)
    # without the method and horizon the structure (Delta_T = A R(T) + B M(T)) cannot be formed: say so
    assert health.method is None and health.truncated is None and health.residual_norm is None
    assert health.spectral_radius is None and health.stable is None and "not computed" in health.note


# ------------------------------------------------------------------ health of the compiled graph (issue 21)

@pytest.fixture(scope="module")
def fir_chain_maps():
    # a FIR design (its own loop has every pole at 0) on a chain actuated at nodes 0, 2, 4
    return synthesize(chain(5, 1.8, [0, 2, 4]), SynthesisProblem(locality=2, comm_speed=1, horizon=8, fir=True,
                                                               input_weight=1.0))


@pytest.mark.parametrize("tol", [0.1, 0.5])
def test_a_fir_design_compiled_with_a_coarse_tolerance_reports_the_loop_it_implements(fir_chain_maps, tol):
    # the design is FIR (radius 0), but the gains the tolerance dropped leave R~, M~ infeasible at
    # every k: the compiled loop has other poles, and the report must give those (old main said 0)
    compiled = compile_maps(fir_chain_maps, tol=tol)
    assert implementation_health(fir_chain_maps).spectral_radius == 0.0
    health = numerical_health(compiled.graph, fir_chain_maps)
    executed = executed_growth(compiled.graph)
    assert health.spectral_radius > 0.5
    assert health.spectral_radius == pytest.approx(executed, rel=1e-3)
    assert health.stable == (executed < 1) and "violate feasibility" in health.note
    # the dense companion of the implemented polynomial (the ablation's tool) agrees to round-off
    from mesocircuit.experiments.loop import companion_radius, implemented_loop

    dense = companion_radius(implemented_loop(compiled.graph).D()[None])[0]
    assert health.spectral_radius == pytest.approx(dense, rel=1e-9)


def test_the_compiled_loop_that_diverges_is_reported_unstable(fir_chain_maps):
    compiled = compile_maps(fir_chain_maps, tol=0.5)
    health = numerical_health(compiled.graph)
    assert health.stable is False and health.spectral_radius > 1.2 and "NOT internally stable" in health.warning
    w = np.zeros((200, compiled.graph.n_states))
    w[0, 1] = 1.0
    assert np.abs(simulate(compiled.graph, w).x_final).max() > 1e10


def test_only_delta_t_gives_the_t_th_root_and_a_common_lag_factor_is_divided_out():
    from mesocircuit.linalg.companion import companion_radius_of
    from mesocircuit.experiments.loop import companion_radius

    rng = np.random.default_rng(5)
    n, T = 6, 12
    zero = sp.csr_array((n, n))
    delta = sp.csr_array(rng.normal(size=(n, n)) * 0.3)
    only_T = companion_radius_of([zero] * (T - 1) + [delta])
    assert only_T.value == pytest.approx(spectral_radius_of(delta).value ** (1 / T), rel=1e-12)
    assert "factor 12" in only_T.note
    # no common factor, but the states 0, 1 close their loop only through D_T: that block is periodic
    # (every cycle 12 steps) and is reduced exactly, the rest is one-step feedback among states 2..5
    slow = rng.normal(size=(2, 2)) * 0.5
    fast = rng.normal(size=(4, 4)) * 0.1
    mixed = [sp.csr_array(sp.block_diag([np.zeros((2, 2)), fast]))] + [zero] * (T - 2) + \
        [sp.csr_array(sp.block_diag([slow, np.zeros((4, 4))]))]
    result = companion_radius_of(mixed)
    expected = max(np.abs(np.linalg.eigvals(slow)).max() ** (1 / T), np.abs(np.linalg.eigvals(fast)).max())
    assert "reduced by their period (up to 12)" in result.note
    assert result.value == pytest.approx(expected, rel=1e-12)
    # lags 4, 8, 12 only: a polynomial in z^4; compare with the dense companion of the whole thing
    D = [zero] * T
    for k in (4, 8, 12):
        D[k - 1] = sp.csr_array(rng.normal(size=(n, n)) * 0.4)
    result = companion_radius_of(D)
    dense = companion_radius(np.stack([d.toarray() for d in D])[None])[0]
    assert "factor 4" in result.note and result.value == pytest.approx(dense, rel=1e-9)
    # every lag present, sparse columns: the history kept per column is its own largest lag
    D = [sp.csr_array(sp.random_array((n, n), density=0.3, rng=rng)) for _ in range(T)]
    assert companion_radius_of(D).value == pytest.approx(companion_radius(np.stack([d.toarray() for d in D])[None])[0],
                                                         rel=1e-9)


def test_a_large_companion_is_bracketed_around_the_exact_radius(paper_compiled, monkeypatch):
    """Above DENSE_LIMIT cells the implemented radius comes from a bracket on the similarity-scaled
    companion (at 10^4 nodes: 2 * 10^5 cells, about 2 s): it must contain the exact (dense) value and
    decide stability."""
    exact = numerical_health(paper_compiled.graph)
    monkeypatch.setattr(spectral_module, "DENSE_LIMIT", 16)
    monkeypatch.setattr(companion_module, "COMPANION_DENSE_LIMIT", 16)
    monkeypatch.setattr(companion_module, "FOURIER_MODES", False)   # the bracket, not the ring's exact modes
    big = numerical_health(paper_compiled.graph)
    assert "similarity-scaled" in big.note and not big.exact
    assert big.bounds[0] <= exact.spectral_radius * (1 + 1e-9) and exact.spectral_radius <= big.bounds[1] * (1 + 1e-9)
    assert big.bounds[1] < 0.65 and big.stable
    assert big.spectral_radius == pytest.approx(exact.spectral_radius, rel=1e-6)


def test_a_small_perturbed_nilpotent_companion_gets_a_verdict_not_a_loose_bracket():
    """A 21-state loop with tiny D_k at every lag k = 1..20 (what dropping 1e-10 gains from an FIR
    design leaves): its companion has 420 cells, just above the dense limit of a plain matrix. Every root
    has |z| < 1 (|z| >= 1 would give |z|^T <= sum_k ||D_k|| |z|^(T-k) <= T eps |z|^(T-1), so |z| <= T eps),
    so the loop is stable; the health pass must say so rather than report an undecided bracket."""
    import scipy.sparse as sp

    from mesocircuit.linalg.companion import companion_radius_of

    rng = np.random.default_rng(3)
    n, T, eps = 21, 20, 1e-10
    D = [sp.csr_array(eps * rng.standard_normal((n, n)) / n) for _ in range(T)]
    r = companion_radius_of(D)
    assert r.upper < 1.0 and r.value < 1.0
    assert r.value >= 0.0
