"""RFD (synthesis/rfd.py): the reweighted column-wise solves reach cvxpy's exact group-lasso optimum, the
kept actuators and the re-solved design, what it finds on the paper's ring, and the refusals."""

from __future__ import annotations

import numpy as np
import pytest

from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import RunSettings, SynthesisProblem, chain, ring, synthesize
from mesocircuit.synthesis.rfd import actuator_subplant


def _jittered_ring(n=8):
    return ring(n, actuated="all", jitter=0.2, seed=1)


# (plant, problem, lambda): centralized rings (actuators can leave), a localized FIR chain, M-Design
CASES = {
    "ring-central": (_jittered_ring, dict(horizon=10), 100.0),
    "ring-central-light": (_jittered_ring, dict(horizon=10), 300.0),
    "chain-local-fir": (lambda: chain(7, spectral_radius=0.9, actuated="all", jitter=0.3, seed=2),
                        dict(horizon=8, locality=2, comm_speed=1, fir=True, input_weight=0.1), 3.0),
    "ring-mdesign": (lambda: ring(6, actuated="all", jitter=0.2, seed=3),
                     dict(method="mdesign", horizon=6, input_weight=0.5), 100.0),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def both(request):
    make, problem, lam = CASES[request.param]
    plant = make()
    problem = SynthesisProblem(rfd=lam, **problem)
    return (plant, problem, synthesize(plant, problem, RunSettings(solver="columnwise")),
            synthesize(plant, problem, RunSettings(solver="cvxpy")))


def test_reweighted_solves_reach_the_exact_group_lasso_optimum(both):
    """The IRLS penalized optimum equals cvxpy/Clarabel's monolithic group lasso to 1e-6 (objective and
    its H2 part), and both keep the same actuators."""
    plant, _, irls, exact = both
    a, b = irls.rfd, exact.rfd
    assert (a.solver, b.solver) == ("irls", "cvxpy-clarabel") and a.converged
    assert a.objective == pytest.approx(b.objective, rel=1e-6)
    assert a.penalized_h2 == pytest.approx(b.penalized_h2, rel=1e-6)
    assert a.kept.tolist() == b.kept.tolist()
    scale = b.row_norms.max()
    assert np.abs(a.row_norms - b.row_norms).max() <= 1e-4 * scale


# solver auto's kinds of case: (plant, problem, lambda, the path auto must take, what its note must say)
AUTO_CASES = {
    "no locality": (_jittered_ring, dict(horizon=10), 100.0, "irls", None),
    "localized, no actuator leaves": (lambda: ring(20, actuated="all", jitter=0.2, seed=1),
                                      dict(horizon=20, locality=2, comm_speed=1, act_delay=0), 20.0, "irls", None),
    "localized, actuators leave": (lambda: ring(20, actuated="all", jitter=0.2, seed=1),
                                   dict(horizon=20, locality=3, comm_speed=1, act_delay=0), 300.0, "cvxpy-clarabel",
                                   "an actuator started leaving"),
}


@pytest.mark.parametrize("kind", sorted(AUTO_CASES))
def test_auto_follows_its_rule_and_reaches_the_exact_optimum(kind):
    """solver "auto" (synthesis/rfd_auto.py): without locality the reweighted solves run to
    convergence; on a localized plant they keep the penalized stage when they converge within the budget with no
    actuator leaving, and hand it to the exact group lasso as soon as an actuator starts leaving. Either way the
    result is the exact group lasso's (objective to 1e-6, the same kept actuators)."""
    make, problem, lam, path, note = AUTO_CASES[kind]
    plant, problem = make(), SynthesisProblem(rfd=lam, **problem)
    auto = synthesize(plant, problem, RunSettings(quiet=True))
    exact = synthesize(plant, problem, RunSettings(solver="cvxpy", quiet=True)).rfd
    assert auto.rfd.solver == path
    said = [n for n in auto.notes if n.startswith("rfd: solver auto")]
    assert (said == []) if note is None else (len(said) == 1 and note in said[0])
    assert auto.rfd.objective == pytest.approx(exact.objective, rel=1e-6)
    assert auto.rfd.kept.tolist() == exact.kept.tolist()


def test_auto_hands_over_when_the_budget_runs_out(monkeypatch):
    """The budget is what the rule says: None without locality; on the localized case that converges (24
    reweighted iterations) it allows more than the reweighted solves need, and with no budget share left (at
    least AUTO_PROBE_ITERATIONS) the exact group lasso takes over after those iterations, with the same optimum."""
    from mesocircuit.synthesis import rfd_auto

    make, problem, lam, _, _ = AUTO_CASES["localized, no actuator leaves"]
    plant, problem = make(), SynthesisProblem(rfd=lam, **problem)
    assert rfd_auto.auto_iteration_budget(_jittered_ring(), SynthesisProblem(horizon=10)) is None
    reweighted = synthesize(plant, problem, RunSettings(solver="columnwise", quiet=True)).rfd
    budget = rfd_auto.auto_iteration_budget(plant, problem.replace(rfd=None))
    assert reweighted.converged and reweighted.iterations < budget
    monkeypatch.setattr(rfd_auto, "AUTO_CAP_SHARE", 0.0)
    assert rfd_auto.auto_iteration_budget(plant, problem.replace(rfd=None)) == rfd_auto.AUTO_PROBE_ITERATIONS
    maps = synthesize(plant, problem, RunSettings(quiet=True))
    assert maps.rfd.solver == "cvxpy-clarabel"
    handed = f"after {rfd_auto.AUTO_PROBE_ITERATIONS} reweighted iterations they had not converged"
    assert any(handed in n for n in maps.notes)
    assert maps.rfd.objective == pytest.approx(reweighted.objective, rel=1e-6)
    assert maps.rfd.kept.tolist() == reweighted.kept.tolist()


def test_no_locality_columns_share_one_factorization_with_the_per_column_optimum():
    """Without locality every column has the same local problem: the shared sparse factorization
    (synthesis/reweighted.py) gives each column's exact optimum, equal to the per-column KKT solves."""
    from mesocircuit.synthesis.batched import solve_columns_one_by_one
    from mesocircuit.synthesis.columns import ColumnContext
    from mesocircuit.synthesis.hops import locality_hops
    from mesocircuit.synthesis.reweighted import shares_one_problem, solve_shared_columns
    from mesocircuit.synthesis.weights import weight_matrices

    plant = _jittered_ring(6)
    for problem in (SynthesisProblem(horizon=8, input_weight=0.3), SynthesisProblem(horizon=6, fir=True),
                    SynthesisProblem(method="mdesign", causal=False, horizon=6)):
        Q, Ru = weight_matrices(plant, problem)
        ctx = ColumnContext.build(plant, problem, locality_hops(plant, False, None), Q, Ru)
        assert shares_one_problem(ctx)
        shared = solve_shared_columns(ctx, plant.n_states)
        alone = solve_columns_one_by_one(ctx, np.arange(plant.n_states))
        for a, b in zip(shared[:4], alone[:4]):
            assert np.array_equal(a, b)
        assert np.abs(shared[4] - alone[4]).max() <= 1e-10 * np.abs(alone[4]).max()


def test_the_final_design_is_the_h2_optimum_with_the_kept_actuators_only(both):
    plant, problem, maps, _ = both
    record = maps.rfd
    assert maps.plant.n_inputs == record.kept.size
    assert maps.plant.actuator_node.tolist() == plant.actuator_node[record.kept].tolist()
    alone = synthesize(actuator_subplant(plant, record.kept), problem.replace(rfd=None), RunSettings())
    assert maps.h2_cost == pytest.approx(alone.h2_cost, rel=1e-12) == record.final_h2
    # fewer actuators cost more than all of them, and the penalized stage's H2 more than the unpenalized one
    assert record.final_h2 >= record.unpenalized_h2 * (1 - 1e-9)
    assert record.penalized_h2 >= record.unpenalized_h2 * (1 - 1e-9)
    assert record.final_normalized == pytest.approx(record.final_h2 / maps.lqr_cost, rel=1e-12)


def test_some_case_drops_actuators_and_the_dropped_rows_are_zero(both):
    plant, _, maps, exact = both
    dropped = np.setdiff1d(np.arange(plant.n_inputs), maps.rfd.kept)
    assert np.all(exact.rfd.row_norms[dropped] <= 1e-6 * exact.rfd.row_norms.max())


def test_every_case_chooses(both):
    """Each case keeps a proper subset of its actuators (else the comparison above shows little)."""
    plant, _, maps, _ = both
    assert 0 < maps.rfd.kept.size < plant.n_inputs


def test_the_paper_ring_keeps_its_four_equivalent_actuators(paper_spec, paper_maps):
    """On the paper's ring every actuator is the rotation of another (equal row norms) and each is needed
    (a = 1.8, d = 2): RFD keeps all four even at lambda = 1000, and the final design is the paper's."""
    problem = paper_spec.problem.replace(rfd=1000.0)
    maps = synthesize(paper_spec.plant, problem, paper_spec.settings)
    norms = maps.rfd.row_norms
    assert maps.rfd.solver == "irls" and maps.rfd.iterations <= 6   # auto: a symmetric plant converges at once
    assert maps.rfd.kept_nodes.tolist() == [0, 2, 4, 6]
    assert np.ptp(norms) <= 1e-6 * norms.max()
    assert maps.h2_cost == pytest.approx(paper_maps.h2_cost, rel=1e-10)
    assert maps.normalized_cost == pytest.approx(paper_maps.normalized_cost, rel=1e-10)
    assert maps.rfd.penalized_h2 > paper_maps.h2_cost * (1 + 1e-3)   # the penalty shrank the rows


def test_without_rfd_nothing_changes(paper_spec, paper_maps):
    assert paper_spec.problem.rfd is None and paper_maps.rfd is None
    assert "rfd" not in repr(paper_spec.problem)


def test_lqr_ignores_rfd_and_says_so(paper_spec):
    plain = synthesize(paper_spec.plant, paper_spec.problem.replace(method="lqr"))
    maps = synthesize(paper_spec.plant, paper_spec.problem.replace(method="lqr", rfd=1.0))
    assert np.array_equal(maps.K, plain.K) and maps.rfd is None
    assert any("rfd = 1 does not apply" in note for note in maps.notes)


def test_a_lambda_that_drops_every_actuator_is_refused():
    plant = chain(5, spectral_radius=0.5, actuated="all")
    with pytest.raises(InputError, match="drops every actuator"):
        synthesize(plant, SynthesisProblem(horizon=5, input_weight=1.0, rfd=1e4))


@pytest.mark.parametrize("changes, says", [
    (dict(rfd=-1.0), "rfd must be a finite number lambda >= 0"),
    (dict(rfd=float("inf")), "rfd must be a finite number"),
    (dict(rfd="big"), "rfd must be a finite number"),
    (dict(rfd=1.0, rfd_variant="m2"), "rfd_variant 'm2' is unknown"),
    (dict(rfd=1.0, rfd_variant="m1", method="mdesign"), "causal M-Design has M(0) free"),
])
def test_bad_rfd_fields_are_refused(changes, says):
    with pytest.raises(InputError, match=None) as info:
        SynthesisProblem(**changes)
    assert says in str(info.value) and "\n" not in str(info.value)
