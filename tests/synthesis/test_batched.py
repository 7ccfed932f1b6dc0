"""Batched column solves: same-shape columns solved together give the per-column KKT solution (to
within round-off times the column's conditioning), on heterogeneous plants where every column is its own problem, in every problem variant."""

import numpy as np
import pytest

from mesocircuit.synthesis import SynthesisProblem, chain, grid, ring, synthesize
from mesocircuit.synthesis.batched import batched_context, plan_batches, solve_batch, solve_columns_one_by_one
from mesocircuit.synthesis.columns import ColumnContext
from mesocircuit.synthesis.hops import hop_table, hops_within
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.weights import weight_matrices


def _context(plant, problem):
    Q, Ru = weight_matrices(plant, problem)
    radius = problem.radius(np.arange(problem.T + 1))
    wide = hop_table(plant.topology, radius.max() + 1)
    return ColumnContext.build(plant, problem, hops_within(wide, radius.max()), Q, Ru), wide


def _dense(triplets, plant, T):
    kind, k, row, col, val = triplets
    out = np.zeros((2, T + 1, max(plant.n_states, plant.n_inputs), plant.n_states))
    np.add.at(out, (kind.astype(int), k, row, col), val)
    return out


SLS = dict(locality=2, comm_speed=1, horizon=20)


def _kkt_condition(ctx, j) -> float:
    from mesocircuit.synthesis.columns import assemble_column

    col = assemble_column(ctx, int(j))
    n, p = col.H.shape[0], col.C.shape[0]
    return float(np.linalg.cond(np.block([[col.H, col.C.T], [col.C, np.zeros((p, p))]])))


@pytest.mark.parametrize("plant, problem", [
    pytest.param(ring(200, jitter=0.1, seed=0), SynthesisProblem(**SLS), id="jittered-ring200"),
    pytest.param(grid(12, 12, actuated="all", jitter=0.1, seed=0), SynthesisProblem(**{**SLS, "horizon": 8}),
                 id="jittered-grid12x12"),
    pytest.param(chain(40, jitter=0.1, seed=1), SynthesisProblem(**SLS), id="jittered-chain"),
    pytest.param(ring(60, jitter=0.2), SynthesisProblem(method="mdesign", **{**SLS, "horizon": 12}), id="mdesign"),
    pytest.param(ring(40, actuated="all", jitter=0.1), SynthesisProblem(**{**SLS, "fir": True, "horizon": 8},
                                                                      input_weight=1.0), id="fir"),
    pytest.param(ring(40, actuated="all", jitter=0.1), SynthesisProblem(locality=3, comm_speed=2, act_delay=1,
                                                                      horizon=10), id="delays"),
    pytest.param(ring(40, actuated="all", jitter=0.1), SynthesisProblem(locality=3, comm_speed=2, sense_delay=1,
                                                                      horizon=12), id="sense-delay"),
])
def test_batched_and_per_column_solves_agree(plant, problem):
    ctx, wide = _context(plant, problem)
    batched = batched_context(ctx, plant, wide)
    assert batched.layout is not None  # this plant's columns really are batched
    columns = np.arange(plant.n_states)
    batches = plan_batches(batched.layout, columns, problem.T)
    assert len(batches) < columns.size / 4  # many columns per batch
    assert np.array_equal(np.sort(np.concatenate(batches)), columns)
    together = tuple(np.concatenate(p) for p in zip(*[solve_batch(batched, batched.layout, b) for b in batches]))
    alone = solve_columns_one_by_one(ctx, columns)
    assert together[0].size == alone[0].size  # the same variables: every support entry of every column
    a, b = _dense(together, plant, problem.T), _dense(alone, plant, problem.T)
    assert np.abs(b).max() > 0.5  # a real solution, not two zeros agreeing
    # two exact solves of one strictly convex problem differ by the round-off of each, amplified by the
    # column's conditioning: 1e3 eps |z| always (far above round-off), kappa(KKT) eps |z| where larger
    diff = np.abs(a - b).max(axis=(0, 1, 2))
    size = np.abs(b).max(axis=(0, 1, 2))
    eps = np.finfo(float).eps
    for j in np.flatnonzero(diff > 1e3 * eps * size):
        assert diff[j] <= 1e2 * eps * _kkt_condition(ctx, j) * size[j], f"column {j}: {diff[j]:.3g}"


def test_synthesize_on_a_jittered_ring_is_feasible_and_matches_the_per_column_optimum(check_maps):
    plant = ring(120, jitter=0.1, seed=5)
    maps = check_maps(synthesize(plant, SynthesisProblem(**SLS)))
    ctx, _ = _context(plant, SynthesisProblem(**SLS))
    alone = _dense(solve_columns_one_by_one(ctx, np.arange(plant.n_states)), plant, 20)
    R = np.stack([r.toarray() for r in maps.R])
    assert np.abs(R - alone[0, :, :plant.n_states]).max() <= 1e-10


def test_plants_without_the_common_structure_are_solved_column_by_column(check_maps):
    # two states and two actuators per node: no canonical ball of states, so the per-column path is used
    import scipy.sparse as sp

    base = ring(10, actuated="all")
    A = sp.kron(base.A, sp.identity(2)).tocsr() * 0.5
    B = sp.kron(base.B, sp.identity(2)).tocsr()
    plant = Plant(A=A, B=B, state_node=np.repeat(np.arange(10), 2), actuator_node=np.repeat(np.arange(10), 2),
                  topology=base.topology)
    problem = SynthesisProblem(**SLS)
    ctx, wide = _context(plant, problem)
    assert batched_context(ctx, plant, wide).layout is None
    check_maps(synthesize(plant, problem))


def test_an_infeasible_batch_still_names_the_failing_column():
    from mesocircuit.core.errors import InfeasibleError

    with pytest.raises(InfeasibleError, match="locality"):
        synthesize(grid(8, 8, jitter=0.1), SynthesisProblem(locality=2, comm_speed=1, horizon=10))
