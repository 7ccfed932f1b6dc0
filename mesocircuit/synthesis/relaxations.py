"""The relaxations an infeasibility diagnosis tries (locality d + 1, ...; faster communication; shorter
actuation / sensing delays; more actuators near the failing node; a longer horizon or no FIR), each axis
over a bounded list of values, mildest first, and their verdict: the failing columns re-solved, then every
distinct local problem of the relaxed synthesis (column classes), by the synthesis's own column solves."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.synthesis.controllability import PBH_LIMIT
from mesocircuit.synthesis.plant import Plant, with_actuators
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["relaxation_axes", "shorter_delays", "actuator_shells", "local_unknowns", "verify_relaxation",
           "first_infeasible", "infeasible_columns", "representative_columns", "MAX_COLUMNS", "MAX_LOCAL_UNKNOWNS",
           "MAX_DELAY_TRIES"]

# at most this many columns are re-solved per relaxation (the failing ones first)
MAX_COLUMNS = 256
# a relaxation whose local column problem would exceed this many unknowns is not solved
MAX_LOCAL_UNKNOWNS = 6000
# at most this many shorter actuation / sensing delays are tried (see shorter_delays)
MAX_DELAY_TRIES = 8
_SPEEDS = (0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)


def _adjacency(plant: Plant, directed: bool = False) -> sp.csr_array:
    """The node graph locality counts hops on: the topology, or the plant's couplings u -> v (directed)."""
    from mesocircuit.synthesis.hops import coupling_adjacency

    return (coupling_adjacency(plant) if directed else plant.adjacency).astype(float)


def _local_hops(plant: Plant, nodes: np.ndarray, radius: float, directed: bool = False) -> sp.csr_array:
    """Node hop table (hop + 1 stored) with rows only for `nodes` (the sources), within `radius` hops."""
    from scipy.sparse.csgraph import dijkstra

    n = plant.n_nodes
    adj = _adjacency(plant, directed)
    limit = np.inf if not np.isfinite(radius) else float(radius) + 0.5
    dist = dijkstra(adj, unweighted=True, indices=nodes, limit=limit)
    rows, cols = np.nonzero(np.isfinite(dist))
    table = sp.csr_array((dist[rows, cols].astype(np.int32) + 1, (nodes[rows], cols)), shape=(n, n))
    table.sort_indices()
    return table


def first_infeasible(plant: Plant, problem: SynthesisProblem, columns) -> int | None:
    """The first of `columns` whose local problem is infeasible (None: all are feasible)."""
    bad = infeasible_columns(plant, problem, columns, first_only=True)
    return bad[0] if bad else None


def infeasible_columns(plant: Plant, problem: SynthesisProblem, columns, first_only: bool = False) -> list:
    """Those of `columns` whose local problems are infeasible (only the first one with `first_only`)."""
    from mesocircuit.core.threads import one_blas_thread

    from mesocircuit.synthesis.columns import ColumnContext, ColumnInfeasible, assemble_column, solve_column_kkt
    from mesocircuit.synthesis.weights import weight_matrices

    columns = np.asarray(list(columns), dtype=np.int64)
    Q, Ru = weight_matrices(plant, problem)
    rmax = float(problem.radius(np.arange(problem.T + 1)).max())
    hops = _local_hops(plant, unique(plant.state_node[columns]), rmax, problem.directed)
    ctx = ColumnContext.build(plant, problem, hops, Q, Ru)
    bad = []
    with one_blas_thread():
        for j in columns:
            try:
                solve_column_kkt(assemble_column(ctx, int(j)))
            except ColumnInfeasible:
                bad.append(int(j))
                if first_only:
                    break
    return bad


def representative_columns(plant: Plant, problem: SynthesisProblem) -> np.ndarray:
    """Columns standing for every distinct local problem (all columns when classes do not apply)."""
    from mesocircuit.synthesis.classes import column_classes
    from mesocircuit.synthesis.hops import node_hops
    from mesocircuit.synthesis.weights import weight_matrices

    rmax = float(problem.radius(np.arange(problem.T + 1)).max())
    if not np.isfinite(rmax) or problem.directed:   # classes assume the topology's symmetric balls
        return np.arange(plant.n_states)
    Q, Ru = weight_matrices(plant, problem)
    return column_classes(plant, Q, Ru, rmax, node_hops(plant, rmax + 1)).representative


def relaxation_axes(plant: Plant, problem: SynthesisProblem, node: int):
    """(parameter, [(value, plant, problem), ...]) per axis, mildest first, for a failure at `node`; and the
    axes at their limit (never tried)."""
    axes, at_limit = [], []
    d, c, a, T = problem.locality, problem.comm_speed, problem.act_delay, problem.T
    if d is None:
        at_limit.append("locality")
    else:
        ecc = _eccentricity(plant, node, problem.directed)
        values = list(range(d + 1, min(ecc, d + 12)))     # d >= eccentricity constrains nothing
        if plant.n_states <= PBH_LIMIT:
            values.append(None)
        axes.append(("locality", [(v, plant, problem.replace(locality=v)) for v in values]))
    if c is None:
        at_limit.append("comm_speed")
    else:
        values = [v for v in _SPEEDS if v > c] + [None]
        axes.append(("comm_speed", [(v, plant, problem.replace(comm_speed=v)) for v in values]))
    if a == 0:
        at_limit.append("act_delay")
    else:
        axes.append(("act_delay", [(v, plant, problem.replace(act_delay=v)) for v in shorter_delays(a, T)]))
    s = getattr(problem, "sense_delay", None)
    if s is not None:
        if s == 0:
            at_limit.append("sense_delay")
        else:
            axes.append(("sense_delay", [(v, plant, problem.replace(sense_delay=v)) for v in shorter_delays(s, T)]))
    missing = np.setdiff1d(np.arange(plant.n_nodes), plant.actuated_nodes)
    if missing.size == 0:
        at_limit.append("actuated")
    elif np.isscalar(problem.input_weight):
        axes.append(("actuated", [(tuple(int(v) for v in shell), with_actuators(plant, shell), problem)
                                  for shell in actuator_shells(plant, node, missing)]))
    if problem.fir:
        horizons = sorted({T + 1, T + 2, T + 4, T + 8, 2 * T, 4 * T})
        axes.append(("horizon", [(v, plant, problem.replace(horizon=v)) for v in horizons]))
        axes.append(("fir", [(False, plant, problem.replace(fir=False))]))
    return axes, at_limit


def shorter_delays(delay: int, horizon: int) -> list:
    """The shorter delays (actuation a or sensing s) worth trying, mildest first: at most
    MAX_DELAY_TRIES values, whatever `delay` is. Every delay >= T + 1 constrains R(k), M(k) (k <= T)
    the same way (nothing crosses a link, no actuator acts), so the mildest is min(delay - 1, T);
    below it the steps back off geometrically (1, 2, 4, ... shorter) down to 0."""
    top = min(int(delay) - 1, int(horizon))
    if top < 0:
        return []
    values, step = [top], 1
    while values[-1] > 0 and len(values) < MAX_DELAY_TRIES - 1:
        values.append(max(0, top - step))
        step *= 2
    if values[-1] != 0:
        values.append(0)
    return values


def _hops_from(plant: Plant, node: int, directed: bool = False) -> np.ndarray:
    """Hop distance from `node` to every node (inf: another component, or unreachable along couplings)."""
    from scipy.sparse.csgraph import dijkstra

    return dijkstra(_adjacency(plant, directed), unweighted=True, indices=[node])[0]


def _eccentricity(plant: Plant, node: int, directed: bool = False) -> int:
    dist = _hops_from(plant, node, directed)
    return int(dist[np.isfinite(dist)].max(initial=0))


def actuator_shells(plant: Plant, node: int, missing: np.ndarray) -> list:
    """Unactuated nodes within h hops of `node`, h = 0, 1, ... (each list a strict superset)."""
    dist = _hops_from(plant, node)
    shells, seen = [], 0
    for h in unique(dist[missing][np.isfinite(dist[missing])]):
        shell = np.sort(missing[dist[missing] <= h])
        if shell.size > seen:
            shells.append(shell)
            seen = shell.size
        if len(shells) >= 6:
            break
    return shells


def local_unknowns(plant: Plant, problem: SynthesisProblem, column: int) -> int:
    """Unknowns of the column's local problem: (T + 1) x (states + actuators within the largest radius)."""
    rmax = float(problem.radius(np.arange(problem.T + 1)).max())
    node = np.asarray([plant.state_node[column]])
    ball = _local_hops(plant, node, rmax, problem.directed).indices
    inside = np.isin(plant.state_node, ball).sum() + np.isin(plant.actuator_node, ball).sum()
    return int((problem.T + 1) * inside)


def verify_relaxation(plant: Plant, problem: SynthesisProblem, failing: list) -> tuple[bool, str]:
    """(feasible, detail) of a relaxed problem: feasible on the failing columns and on every distinct local
    problem of the relaxed synthesis, by the same verdict (columns.solve_column_kkt) as the synthesis itself."""
    from mesocircuit.synthesis.columns import ColumnNumericalFailure

    try:
        bad = first_infeasible(plant, problem, failing)
        if bad is not None:
            return False, f"column {bad} still infeasible"
        reps = representative_columns(plant, problem)
        checked = reps[:MAX_COLUMNS]
        bad = first_infeasible(plant, problem, checked)
    except ColumnNumericalFailure as exc:
        return False, f"not decided: numerical failure ({exc})"
    if bad is not None:
        return False, f"column {bad} becomes infeasible instead"
    if checked.size < reps.size:
        return True, f"checked on {checked.size} of {reps.size} distinct columns"
    return True, "checked on every distinct column"
