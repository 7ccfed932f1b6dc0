"""Property tests over random networks and problems: every synthesis either returns maps that are
feasible, stay inside their supports, compile to a causal graph that reproduces them when executed
and whose realized pathway counts match what the maps say; or it raises one of the documented
errors (InputError, InfeasibleError, SolverError). Never an unexplained exception.

The expected pathway counts are recomputed here from the maps and the compile tolerance alone
(DESIGN.md section 5), independently of the compiler and the analysis passes.
"""

from __future__ import annotations

import dataclasses

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import event, given, note, settings
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

from mesocircuit.analysis import check_causality, check_realization, classify_edges, count_pathways
from mesocircuit.realizations.compile import DEFAULT_TOL, compile_maps
from mesocircuit.core.errors import InfeasibleError, InputError, SolverError
from mesocircuit.realizations import realization_for
from mesocircuit.synthesis import SynthesisProblem, chain, from_graph, grid, ring, synthesize
from mesocircuit.synthesis.maps import feasibility_residuals

import _tolerance
from _budget import budget

DOCUMENTED = (InputError, InfeasibleError, SolverError)
FEASIBILITY_TOL = 1e-8
REALIZATION_TOL = 1e-8

# budgets: the full count runs under HYPOTHESIS_PROFILE=ci (.ci/run), a share of it in `make test`;
# the profiles (tests/conftest.py) make every run reproducible (no database, derandomized)


# ------------------------------------------------------------------ strategies

@st.composite
def topologies(draw, max_nodes: int = 30):
    """(description, builder(actuated) -> Plant, n_nodes) for rings, chains, grids and random graphs."""
    kind = draw(st.sampled_from(["ring", "chain", "grid", "watts_strogatz", "tree_plus"]))
    radius = draw(st.sampled_from([0.5, 1.0, 1.8, 2.5]))
    if kind == "ring":
        n = draw(st.integers(3, max_nodes))
        return f"ring({n}, {radius})", (lambda act: ring(n, radius, act)), n
    if kind == "chain":
        n = draw(st.integers(2, max_nodes))
        return f"chain({n}, {radius})", (lambda act: chain(n, radius, act)), n
    if kind == "grid":
        rows = draw(st.integers(1, 5))
        cols = draw(st.integers(2 if rows == 1 else 1, max_nodes // rows))
        return f"grid({rows}, {cols}, {radius})", (lambda act: grid(rows, cols, radius, act)), rows * cols
    seed = draw(st.integers(0, 2**31 - 1))
    self_weight = draw(st.sampled_from([None, 0.0, 1.0]))
    if kind == "watts_strogatz":
        n = draw(st.integers(4, max_nodes))
        k = draw(st.sampled_from([2, 3, 4]))
        p = draw(st.sampled_from([0.0, 0.3, 1.0]))
        g = nx.connected_watts_strogatz_graph(n, k, p, tries=200, seed=seed)
    else:
        n = draw(st.integers(2, max_nodes))
        g = nx.random_labeled_tree(n, seed=seed)
        extra = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=6))
        g.add_edges_from((u, v) for u, v in extra if u != v)
    edges = sorted(tuple(sorted(e)) for e in g.edges)
    desc = f"from_graph(edges={edges}, spectral_radius={radius}, self_weight={self_weight})"
    return desc, (lambda act: from_graph(nx.Graph(g), actuated=act, spectral_radius=radius,
                                         self_weight=self_weight)), n


@st.composite
def cases(draw, methods=("sls",)):
    desc, build, n = draw(topologies())
    actuated = sorted(draw(st.sets(st.integers(0, n - 1), min_size=1, max_size=n)))
    method = draw(st.sampled_from(methods))
    problem = dict(
        method=method,
        horizon=draw(st.integers(2, 8)),
        locality=draw(st.sampled_from([None, 0, 1, 2, 3])),
        comm_speed=draw(st.sampled_from([0.5, 1, 2, None])),
        act_delay=draw(st.sampled_from([0, 1])),
        fir=draw(st.sampled_from([False, False, True])),
        input_weight=draw(st.sampled_from([1e-6, 1e-2, 1.0])),
    )
    if method == "mdesign":
        problem["causal"] = draw(st.booleans())
    tol = draw(st.sampled_from([DEFAULT_TOL, DEFAULT_TOL, 0.0, 1e-4, 0.3]))
    return desc, build, actuated, problem, tol


# ------------------------------------------------------------------ independent expectations

def _scale(maps) -> float:
    return _tolerance.scale(maps.R, maps.M)


def _candidate_gains(maps):
    """(matrix, row, col, value) of every gain the realization uses: R(k >= 2) and M(k >= 1) for SLS,
    M(k >= 0) for M-Design, K for LQR (matrix 0 = R, 1 = M or K)."""
    rows = []
    if maps.method == "lqr":
        K = np.asarray(maps.K)
        r, c = np.nonzero(K)
        rows.append((np.ones(r.size, int), r, c, K[r, c]))
    else:
        if maps.method == "sls":
            for k in range(2, maps.horizon + 1):
                d = maps.R[k].toarray()
                r, c = np.nonzero(d)
                rows.append((np.zeros(r.size, int), r, c, d[r, c]))
        for k in range(0 if maps.method == "mdesign" else 1, maps.horizon + 1):
            d = maps.M[k].toarray()
            r, c = np.nonzero(d)
            rows.append((np.ones(r.size, int), r, c, d[r, c]))
    return tuple(np.concatenate([x[i] for x in rows]) if rows else np.zeros(0) for i in range(4))


def expected_pathways(maps, tol: float) -> tuple[dict, int]:
    """Realized counts from the maps and the tolerance (DESIGN.md section 5):
    forward = actuated nodes with a kept M (K) gain in their row; predictive = nodes with a kept
    R(k >= 2) gain (a nonzero x-hat); communicative = cross-node ordered pairs (j -> i) where node i
    reads delta-hat of a state j that has an x-hat (otherwise delta-hat_j = x_j is sensed, forward
    information); links = every cross-node pair read."""
    plant = maps.plant
    state_node, act_node = np.asarray(plant.state_node), np.asarray(plant.actuator_node)
    matrix, row, col, value = _candidate_gains(maps)
    peak = float(np.abs(value).max(initial=0.0))
    keep = (np.abs(value) > tol * peak) if peak > 0 else np.zeros(value.size, bool)
    matrix, row, col = matrix[keep].astype(int), row[keep].astype(int), col[keep].astype(int)
    is_r = matrix == 0
    forward = len(set(act_node[row[~is_r]].tolist()))
    predictive = len(set(state_node[row[is_r]].tolist())) if maps.method == "sls" else 0
    has_xhat = np.zeros(plant.n_states, bool)
    has_xhat[row[is_r]] = True
    reader = np.where(is_r, state_node[np.minimum(row, plant.n_states - 1)],
                      act_node[np.minimum(row, plant.n_inputs - 1)])
    source = state_node[col]
    cross = reader != source
    links = {(int(s), int(r)) for s, r in zip(source[cross], reader[cross])}
    comm = ({(int(s), int(r)) for s, r, j in zip(source[cross], reader[cross], col[cross]) if has_xhat[j]}
            if maps.method == "sls" else set())
    return {"forward": forward, "predictive_ifp": predictive, "communicative_ifp": len(comm)}, len(links)


def expected_allowed(maps) -> dict:
    """Allowed counts from the constraint supports alone."""
    plant = maps.plant
    state_node, act_node = np.asarray(plant.state_node), np.asarray(plant.actuator_node)
    T = maps.horizon
    if maps.method == "lqr":
        m_masks = [np.asarray(maps.K) != 0]
        r_masks = []
    else:
        m_masks = [maps.support_M(k).toarray() for k in range(T + 1)]
        r_masks = [maps.support_R(k).toarray() for k in range(2, T + 1)] if maps.method == "sls" else []
    forward = {int(act_node[p]) for mask in m_masks for p in np.nonzero(mask.any(axis=1))[0]}
    predictive = {int(state_node[i]) for mask in r_masks for i in np.nonzero(mask.any(axis=1))[0]}
    pairs = set()
    for mask, rnode in [(m, act_node) for m in m_masks] + [(r, state_node) for r in r_masks]:
        for i, j in zip(*np.nonzero(mask)):
            if rnode[i] != state_node[j]:
                pairs.add((int(state_node[j]), int(rnode[i])))
    comm = len(pairs) if maps.method == "sls" else 0
    return {"forward": len(forward), "predictive_ifp": len(predictive), "communicative_ifp": comm}


# ------------------------------------------------------------------ the property

def _note(text: str) -> None:
    try:
        note(text)
    except InvalidArgument:  # called outside a Hypothesis test (a regression test or a script)
        pass


def _event(text: str) -> None:
    try:
        event(text)
    except InvalidArgument:
        pass


def check_case(desc, build, actuated, problem_kwargs, tol):
    _note(f"plant: {desc}, actuated={actuated}")
    _note(f"problem: {problem_kwargs}, tol={tol}")
    try:
        plant = build(actuated)
        problem = SynthesisProblem(**problem_kwargs)
        maps = synthesize(plant, problem)
    except DOCUMENTED as exc:
        _event(f"raised {type(exc).__name__}")
        assert str(exc).strip(), "a documented error must carry a message"
        return None
    _event(f"solved {problem_kwargs['method']}")
    scale = _scale(maps)
    T = maps.horizon
    assert len(maps.R) == len(maps.M) == T + 1

    # feasibility: R(k+1) = A R(k) + B M(k) (+ I at k = 0), and A R(T) + B M(T) = 0 for FIR
    feas = float(np.max(maps.feasibility_residual, initial=0.0))
    assert np.all(np.isfinite(maps.feasibility_residual))
    assert feas <= FEASIBILITY_TOL * scale, f"feasibility residual {feas:.3g} (scale {scale:.3g})"

    # supports: no stored entry outside support_R(k) / support_M(k); SLS initial conditions
    for k in range(T + 1):
        for name, mat, mask in (("R", maps.R[k], maps.support_R(k)), ("M", maps.M[k], maps.support_M(k))):
            dense, allowed = mat.toarray(), mask.toarray()
            assert dense.shape == allowed.shape
            outside = np.argwhere((dense != 0) & ~allowed)
            assert outside.size == 0, f"{name}({k}) has entries outside its support at {outside[:3].tolist()}"
    if maps.method == "sls":
        assert maps.R[0].nnz == 0 and maps.M[0].nnz == 0
        assert np.abs(maps.R[1].toarray() - np.eye(plant.n_states)).max() <= FEASIBILITY_TOL * scale

    # compile: a causal graph whose execution reproduces the maps (up to the tolerance's price)
    compiled = compile_maps(maps, tol=tol)
    graph = compiled.graph
    causality = check_causality(graph)
    assert causality.ok, causality.violations[:3]
    # the structural edge classes agree with what the compiler meant (raises ClassificationMismatch)
    classify_edges(graph, check=True)
    real = check_realization(graph, maps)
    assert np.isfinite(real.max_error)
    # the compiler prices its tolerance over k <= T; FIR checks also compare k > T with zero
    upto_T = float(np.nanmax(real.per_k[:T + 1]))
    if maps.method == "mdesign":
        # open loop through a (possibly unstable) plant: the executor must agree with the compiler's
        # own closed-loop response, whose deviation from the maps grows with A^k
        assert abs(upto_T - compiled.realization_error) <= REALIZATION_TOL * scale + \
            1e-6 * compiled.realization_error, (upto_T, compiled.realization_error)
    else:
        assert upto_T <= REALIZATION_TOL * scale + 1.01 * compiled.realization_error, \
            (upto_T, compiled.realization_error, scale)
    # every nonzero gain kept (the tolerance's count also holds the support entries solved to exactly 0)
    nonzero = int(np.count_nonzero(realization_for(maps.method).candidate_gains(maps).value))
    if compiled.gains_kept == nonzero and maps.method != "mdesign":
        assert compiled.realization_error <= REALIZATION_TOL * scale, (compiled.realization_error, scale)
        assert real.max_error <= REALIZATION_TOL * scale, (real.max_error, scale)

    # pathway counts, recomputed from the maps and the tolerance
    counts = count_pathways(graph, maps)
    want, want_links = expected_pathways(maps, compiled.tol)
    assert counts.realized == want, (counts.realized, want)
    assert counts.links["realized"] == want_links
    allowed = expected_allowed(maps)
    assert counts.allowed == allowed, (counts.allowed, allowed)
    for key in want:
        assert counts.realized[key] <= counts.allowed[key]
    return maps, compiled


@settings(max_examples=budget(600))
@given(cases(methods=("sls",)))
def test_sls_runs_are_correct_or_a_documented_error(case):
    check_case(*case)


@settings(max_examples=budget(250))
@given(cases(methods=("mdesign",)))
def test_mdesign_runs_are_correct_or_a_documented_error(case):
    check_case(*case)


@settings(max_examples=budget(150))
@given(cases(methods=("lqr",)))
def test_lqr_runs_are_correct_or_a_documented_error(case):
    check_case(*case)


@st.composite
def disconnected_cases(draw):
    """Two separate random trees: SLS and M-Design need a locality bound on such a network."""
    n1, n2 = draw(st.integers(2, 8)), draw(st.integers(2, 8))
    seed = draw(st.integers(0, 2**31 - 1))
    g = nx.disjoint_union(nx.random_labeled_tree(n1, seed=seed), nx.random_labeled_tree(n2, seed=seed + 1))
    n = n1 + n2
    actuated = sorted(draw(st.sets(st.integers(0, n - 1), min_size=1, max_size=n)))
    problem = dict(method=draw(st.sampled_from(["sls", "mdesign", "lqr"])), horizon=draw(st.integers(2, 6)),
                   locality=draw(st.sampled_from([None, 1, 2])), comm_speed=draw(st.sampled_from([1, None])),
                   fir=False, input_weight=1e-2)
    desc = f"from_graph(disjoint trees {sorted(g.edges)}, spectral_radius=0.9, self_weight=1.0)"
    return desc, (lambda act: from_graph(g, actuated=act, spectral_radius=0.9, self_weight=1.0)), actuated, \
        problem, DEFAULT_TOL


@settings(max_examples=budget(60))
@given(disconnected_cases())
def test_disconnected_networks(case):
    desc, build, actuated, problem, tol = case
    if problem["method"] != "lqr" and problem["locality"] is None:
        with pytest.raises(InputError, match="disconnected"):
            synthesize(build(actuated), SynthesisProblem(**problem))
        return
    check_case(*case)


# ------------------------------------------------------------------ regressions found by the properties

def test_lqr_with_fir_flag_is_checked_as_an_infinite_response():
    """LQR's response never ends, so the fir flag must not make the realization check compare the
    steps after T with zero (it reported an error of 3e-4 for this exact, correct graph)."""
    maps = synthesize(chain(3, 0.5, [1, 2]), SynthesisProblem(method="lqr", horizon=5, fir=True,
                                                              input_weight=0.01))
    graph = compile_maps(maps).graph
    report = check_realization(graph, maps)
    assert report.fir is False
    assert report.max_error <= REALIZATION_TOL * _scale(maps)


def _lqr_maps_with_gain(maps, K):
    """`maps` (LQR) with the static gain replaced by K: R(k) = (A + B K)^(k-1), M(k) = K R(k)."""
    A, B = maps.plant.dense_A(), maps.plant.dense_B()
    closed, power = A + B @ K, np.eye(A.shape[0])
    R, M = [np.zeros_like(A)], [np.zeros((B.shape[1], A.shape[0]))]
    for _ in range(maps.horizon):
        R.append(power)
        M.append(K @ power)
        power = closed @ power
    R, M = tuple(sp.csr_array(r) for r in R), tuple(sp.csr_array(x) for x in M)
    feas, residual = feasibility_residuals(maps.plant, R, M, fir=False)
    return dataclasses.replace(maps, K=K, R=R, M=M, feasibility_residual=feas, residual=residual)


def test_dropping_a_tiny_lqr_gain_is_priced_not_hidden():
    """Transient growth can amplify a dropped gain far below the tolerance to a visible error; the
    compiler must report it as the tolerance's price and the executor must agree with that price.
    The edge case is built: every gain of the LQR K is kept well above tol except one, placed at
    1e-3 of tol (a plant whose open loop grows 2.5x per step, so the dropped gain is amplified)."""
    edges = [(0, 1), (1, 6), (1, 23), (2, 7), (3, 14), (3, 21), (3, 29), (4, 28), (5, 19), (5, 28), (6, 10),
             (7, 12), (7, 23), (7, 25), (8, 10), (8, 27), (9, 13), (9, 15), (9, 24), (11, 13), (11, 26),
             (13, 25), (14, 28), (16, 21), (17, 23), (18, 22), (18, 24), (19, 27), (20, 28), (25, 26)]
    plant = from_graph(nx.Graph(edges), actuated=[5, 22], spectral_radius=2.5, self_weight=0.0)
    lqr = synthesize(plant, SynthesisProblem(method="lqr", horizon=7, input_weight=1.0))
    # tol 1e-4: the price of the dropped gain is ~1e10 times the executor's round-off here
    tol = 1e-4
    K = np.asarray(lqr.K)
    peak = float(np.abs(K).max())
    K = np.where(np.abs(K) > 10 * tol * peak, K, 0.0)    # every other gain is kept with margin
    tiny = 1e-3 * tol * peak
    K[0, 5] = tiny                                        # actuator 0 (node 5) on its own node's state
    maps = _lqr_maps_with_gain(lqr, K)
    lossy = compile_maps(maps, tol=tol)
    exact = compile_maps(maps, tol=0.0)
    # tol 0 drops only K's exact zeros (counted among the candidates: every entry of K); tol drops one more
    assert exact.gains_kept == np.count_nonzero(K) and lossy.gains_dropped == exact.gains_dropped + 1
    # not hidden: the price is far above the gain itself (transient growth) and far above round-off
    assert lossy.realization_error > 1e3 * tiny, (lossy.realization_error, tiny)
    assert check_realization(lossy.graph, maps).max_error == pytest.approx(lossy.realization_error, rel=1e-6)
    assert check_realization(exact.graph, maps).max_error <= REALIZATION_TOL * _scale(maps)


def test_fir_with_a_fast_uncontrollable_mode_is_infeasible_not_approximately_fir():
    # regression: K4 with one actuator, where the eigenvalue -1/6 has a 3-dimensional eigenspace the single
    # input cannot reach, so no FIR closed loop exists; (1/6)^8 ~ 6e-7 slipped under the column solver's
    # old 1e-6 acceptance and maps with a feasibility residual of ~4e-7 were reported as optimal
    check_case("from_graph(K4, spectral_radius=0.5)",
               lambda act: from_graph(nx.complete_graph(4), actuated=act, spectral_radius=0.5), [0],
               dict(method="sls", horizon=8, locality=None, comm_speed=0.5, act_delay=0, fir=True,
                    input_weight=1e-6), DEFAULT_TOL)


@pytest.mark.parametrize("plant,problem,tol", [
    # a high tolerance leaves some states without an x-hat: their links carry sensed x, and a link
    # read only by R gains is on the reader's predictive path, not a forward one
    (ring(6), SynthesisProblem(horizon=4, locality=2), 0.5),
    # at k = 1 the actuator reads only its own node (c = 0.5), so x_1 and x_2 reach it only through
    # x-hat_0: their sensor -> delta-hat edges are predictive
    (ring(3, 0.5, [0]), SynthesisProblem(horizon=2, comm_speed=0.5), DEFAULT_TOL),
])
def test_compiler_intent_matches_structure_when_estimates_are_missing(plant, problem, tol):
    from mesocircuit.analysis import analyze

    compiled = compile_maps(synthesize(plant, problem), tol=tol)
    graph = compiled.graph
    assert classify_edges(graph, check=True).mismatched.size == 0
    report = analyze(graph, compiled.maps)
    assert report.causality.ok and report.realization is not None
