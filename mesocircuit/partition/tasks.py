"""The work of one part, as functions a Dask worker runs: solve the part's columns (`solve_part`),
gather its halo's columns into local maps (`local_part`), compile them with the whole graph's gain
tolerance and cut out the part's blocks, facts and shard (`compile_part`).

Why the halo is what it is (r = the largest support radius, H1 = nodes within r of the part, H2 =
within 2 r): a block at an owned node i reads only sources j with hop(i, j) <= r (H1), and what its
edges are (a link carries internal feedback iff state j has an x-hat) depends on row j of R, whose
columns lie within r of j (H2). The local maps hold the columns of every state in H2, cut to the rows
in H2; the halo graph compiled from them is exact at every owned node (its fringe is not, and is
thrown away). Node order is kept (H2 is ascending), so the owned blocks come out in the whole graph's
order, with the same bits."""

from __future__ import annotations

from dataclasses import dataclass, replace

import networkx as nx
import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import GraphBuilder
from mesocircuit.graph.meta import PlantInfo, Provenance
from mesocircuit.core.methods import DEFAULT_REALIZATION, Method
from mesocircuit.partition.layout import Partition, within
from mesocircuit.partition import facts as part_facts
from mesocircuit.partition.tables import part_tables
from mesocircuit.realizations import realization_for
from mesocircuit.synthesis.batched import plan_batches, solve_columns
from mesocircuit.synthesis.classes import ColumnClasses
from mesocircuit.synthesis.maps import ClosedLoopMaps
from mesocircuit.synthesis.hops import locality_hops, transposed
from mesocircuit.synthesis.plant import Plant

__all__ = ["Shared", "LocalPart", "solve_task", "plan_solve", "solve_tasks_of", "part_cost", "local_part", "local_max_gain", "compile_part", "halo_parts", "halo_graph"]


@dataclass(frozen=True, eq=False)
class Shared:
    """What every part task reads (scattered once): the plant (sparse, O(n)), the problem, the column
    context and classes of synthesis, the partition, its halos' radius and the compile settings."""

    plant: Plant
    problem: object
    ctx: object
    classes: ColumnClasses
    adjacency: sp.csr_array
    partition: Partition
    reach: float            # the largest support radius (hops)
    tol: float
    realization: str | None
    realization_check: bool
    batches: list = ()
    task_batches: list = ()
    task_of_rep: np.ndarray | None = None


def halo_nodes(shared: Shared, p: int, factor: int = 2) -> np.ndarray:
    return within(shared.adjacency, shared.partition.nodes(p), factor * shared.reach)


def halo_parts(shared: Shared, p: int) -> np.ndarray:
    """The parts whose columns part p's compile reads (those owning a node of its H2 halo)."""
    return np.unique(shared.partition.part_of[halo_nodes(shared, p)])


def _owned_states(shared: Shared, nodes: np.ndarray) -> np.ndarray:
    mask = np.zeros(shared.plant.n_nodes, dtype=bool)
    mask[nodes] = True
    return np.flatnonzero(mask[shared.plant.state_node])


def solve_task(shared: Shared, t: int):
    """Triplets (kind, k, row, col, value) of the class representatives in solve task t: whole batches
    of synthesis's own plan (a batch's bits depend on its members, so batches are never re-cut)."""
    ctx = shared.ctx
    solved = [solve_columns(ctx, shared.batches[b]) for b in shared.task_batches[t]]
    if not solved:
        return tuple(np.zeros(0, dtype=d) for d in (np.int8, np.int16, np.int64, np.int64, np.float64))
    kind, k, row, col, val = (np.concatenate(x) for x in zip(*solved))
    return kind.astype(np.int8), k.astype(np.int16), row.astype(np.int64), col.astype(np.int64), val


def plan_solve(classes: ColumnClasses, ctx, tasks: int):
    """Synthesis's batches of the class representatives, and consecutive runs of them as `tasks` solve
    tasks; `task_of_rep[j]`: the task solving representative column j (-1: j is no representative)."""
    reps = classes.representative
    if ctx.layout is not None:
        batches = plan_batches(ctx.layout, reps, ctx.T)
    else:    # one column at a time: any cut gives the same bits
        batches = [b for b in np.array_split(reps, max(1, min(tasks * 4, reps.size))) if b.size]
    sizes = np.cumsum([b.size for b in batches])
    cut = np.searchsorted(sizes, sizes[-1] * np.arange(1, tasks) / tasks, side="right")
    edges = np.unique(np.r_[0, cut, len(batches)])
    task_batches = [list(range(a, b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]
    task_of_rep = np.full(classes.class_of.size, -1, dtype=np.int64)
    for t, bs in enumerate(task_batches):
        for b in bs:
            task_of_rep[batches[b]] = t
    return batches, task_batches, task_of_rep


def solve_tasks_of(shared: Shared, p: int) -> np.ndarray:
    """The solve tasks holding the representatives of part p's H2 columns."""
    cols = _owned_states(shared, halo_nodes(shared, p))
    reps = shared.classes.representative[shared.classes.class_of[cols]]
    return np.unique(shared.task_of_rep[reps])


def _expand(classes: ColumnClasses, plant: Plant, triplets, members_wanted: np.ndarray):
    """synthesis.classes.expand_solutions for the columns `members_wanted` only."""
    kind, k, row, col, val = triplets
    order = np.argsort(col, kind="stable")
    kind, k, row, col, val = kind[order], k[order], row[order], col[order], val[order]
    reps = np.unique(col)
    bounds = np.searchsorted(col, reps)
    ends = np.r_[bounds[1:], col.size]
    out = []
    ball, act_at = classes.ball, classes.actuator_at
    wanted_class = classes.class_of[members_wanted]
    for r, s, e in zip(reps, bounds, ends):
        c = int(classes.class_of[r])
        kk, k2, rr, vv = kind[s:e], k[s:e], row[s:e], val[s:e]
        members = members_wanted[wanted_class == c]
        if ball is None:
            out.append((kk, k2, rr, np.full(rr.size, r, dtype=np.int64), vv))
            continue
        node = np.where(kk == 0, rr, plant.actuator_node[np.where(kk == 1, rr, 0)])
        where = np.argsort(ball[r])
        position = where[np.searchsorted(ball[r], node, sorter=where)]
        member_node = ball[members][:, position]
        member_row = np.where(kk[None, :] == 0, member_node, act_at[member_node])
        count = members.size
        out.append((np.tile(kk, count), np.tile(k2, count), member_row.ravel(),
                    np.repeat(members, kk.size), np.tile(vv, count)))
    return tuple(np.concatenate(p) for p in zip(*out))


def part_cost(shared: Shared, local: "LocalPart") -> float:
    """The H2 cost of part p's columns, sum_k ||Q^1/2 R(k) e_j||^2 + ||Ru^1/2 M(k) e_j||^2 (its columns are
    whole in the halo maps: their rows lie within `reach`)."""
    maps = local.maps
    own = local.owned_states_local
    Q = sp.csr_array(shared.ctx.Q)[local.states][:, local.states]
    Ru = sp.csr_array(shared.ctx.Ru)[local.actuators][:, local.actuators]
    total = 0.0
    for elements, weight in ((maps.R, Q), (maps.M, Ru)):
        stacked = sp.hstack([sp.csr_array(e)[:, own] for e in elements], format="csr")
        if stacked.nnz:
            total += float(stacked.multiply(weight @ stacked).sum())
    return total


@dataclass(frozen=True, eq=False)
class LocalPart:
    """Part p's halo maps: `maps` on the sub-plant of the H2 nodes (ascending global order), the maps
    from local to global numbering, and which local nodes the part owns."""

    p: int
    maps: ClosedLoopMaps
    nodes: np.ndarray
    states: np.ndarray
    actuators: np.ndarray
    owned_node: np.ndarray
    owned_states_local: np.ndarray


def _sub_plant(plant: Plant, nodes: np.ndarray):
    node_local = np.full(plant.n_nodes, -1, dtype=np.int64)
    node_local[nodes] = np.arange(nodes.size)
    states = np.flatnonzero(node_local[plant.state_node] >= 0)
    acts = np.flatnonzero(node_local[plant.actuator_node] >= 0)
    if acts.size == 0:
        raise InputError(f"a part's halo ({nodes.size} nodes) holds no actuator; use fewer partitions")
    A = sp.csr_array(sp.csr_array(plant.A)[states][:, states])
    B = sp.csr_array(sp.csr_array(plant.B)[states][:, acts])
    topo = nx.relabel_nodes(plant.topology.subgraph(nodes.tolist()), {int(v): i for i, v in enumerate(nodes)})
    topo = nx.Graph(topo)
    sub = Plant(A=A, B=B, state_node=node_local[plant.state_node[states]], actuator_node=node_local[plant.actuator_node[acts]],
                topology=topo, name=f"{plant.name} (halo)", dt=plant.dt, discretization=plant.discretization)
    return sub, states, acts


def _state_pairs(table: sp.csr_array, row_nodes, col_nodes) -> sp.csr_array:
    out = sp.csr_array(table[row_nodes][:, col_nodes])
    out.sort_indices()
    return out


def local_part(shared: Shared, p: int, *solved) -> LocalPart:
    """Part p's halo maps, from the solved columns of the parts its halo touches."""
    nodes = halo_nodes(shared, p)
    plant, problem = shared.plant, shared.problem
    sub, states, acts = _sub_plant(plant, nodes)
    s_local = np.full(plant.n_states, -1, dtype=np.int64)
    s_local[states] = np.arange(states.size)
    a_local = np.full(plant.n_inputs, -1, dtype=np.int64)
    a_local[acts] = np.arange(acts.size)
    kind, k, row, col, val = (np.concatenate(x) for x in zip(*solved))
    if shared.classes.n_classes < shared.classes.class_of.size:
        kind, k, row, col, val = _expand(shared.classes, plant, (kind, k, row, col, val), states)
    lrow = np.where(kind == 0, s_local[row], a_local[np.minimum(row, plant.n_inputs - 1)])
    lcol = s_local[col]
    keep = (lrow >= 0) & (lcol >= 0)
    kind, k, lrow, lcol, val = kind[keep], k[keep], lrow[keep], lcol[keep], val[keep]
    T = problem.T
    radius = problem.radius(np.arange(T + 1))
    rmax = radius.max()
    node_hops = locality_hops(sub, problem.directed, rmax if np.isfinite(rmax) else None)
    pair_table = transposed(node_hops) if problem.directed else node_hops
    # entries whose halo-local hop exceeds the radius (a path leaving the halo) sit at fringe rows only
    # (a row within `reach` of the part reads columns whose paths stay inside): drop them
    row_node = np.where(kind == 0, sub.state_node[lrow], sub.actuator_node[np.minimum(lrow, acts.size - 1)])
    inside = np.asarray(pair_table[row_node, sub.state_node[lcol]]).ravel() > 0
    kind, k, lrow, lcol, val = kind[inside], k[inside], lrow[inside], lcol[inside], val[inside]
    n, m = states.size, acts.size
    R, M = [], []
    for which, rows, out in ((0, n, R), (1, m, M)):
        for kk in range(T + 1):
            sel = (kind == which) & (k == kk)
            # CSR straight from sorted (row, col): explicit zeros stay, as synthesis leaves them
            order = np.lexsort((lcol[sel], lrow[sel]))
            r_, c_, v_ = lrow[sel][order], lcol[sel][order], val[sel][order]
            indptr = np.searchsorted(r_, np.arange(rows + 1)).astype(np.int32)
            out.append(sp.csr_array((v_, c_.astype(np.int32), indptr), shape=(rows, n)))
    maps = ClosedLoopMaps(plant=sub, problem=problem, R=tuple(R), M=tuple(M),
                          state_hops=_state_pairs(pair_table, sub.state_node, sub.state_node),
                          actuator_hops=_state_pairs(pair_table, sub.actuator_node, sub.state_node),
                          radius=radius, h2_cost=float("nan"), lqr_cost=None,
                          feasibility_residual=np.zeros(T + 1), residual=None, solver="columnwise",
                          backend="dask")
    owned_node = np.zeros(nodes.size, dtype=bool)
    owned_node[np.searchsorted(nodes, shared.partition.nodes(p))] = True
    owned_states_local = np.flatnonzero(owned_node[sub.state_node])
    return LocalPart(p=p, maps=maps, nodes=nodes, states=states, actuators=acts, owned_node=owned_node,
                     owned_states_local=owned_states_local)


def local_max_gain(shared: Shared, local: LocalPart) -> float:
    """The largest |candidate gain| in the part's own columns (the whole graph's tolerance is relative
    to the largest over all parts)."""
    real = realization_for(Method(local.maps.method), shared.realization)
    gains = real.candidate_gains(local.maps)
    own = np.isin(gains.col, local.owned_states_local)
    return float(np.abs(gains.value[own]).max(initial=0.0))


def _provenance(maps: ClosedLoopMaps, tol: float) -> Provenance:
    problem = maps.problem
    return Provenance(method=maps.method, horizon=maps.horizon, fir=bool(problem.fir), locality=problem.locality,
                      comm_speed=problem.comm_speed, act_delay=problem.act_delay,
                      sense_delay=int(problem.sense_delay), tol=float(tol),
                      locality_graph="directed" if getattr(problem, "directed", False) else None)


def halo_graph(shared: Shared, local: LocalPart, max_gain: float):
    """The compiled halo graph (exact at the owned nodes) and the kept gains, with the whole graph's
    tolerance `tol * max_gain`."""
    maps = local.maps
    method = Method(maps.method)
    real = realization_for(method, shared.realization)
    gains = real.candidate_gains(maps)
    keep = np.abs(gains.value) > shared.tol * max_gain
    if max_gain == 0.0:
        keep[:] = False
    kept = gains.subset(keep)
    own = np.isin(gains.col, local.owned_states_local)
    dropped_own = int(np.count_nonzero(~keep & own))
    kept_own = int(np.count_nonzero(keep & own))
    provenance = replace(_provenance(maps, shared.tol), gains_dropped=int(np.count_nonzero(~keep)),
                         realization=None if real.name == DEFAULT_REALIZATION[method] else real.name.value)
    plant = maps.plant
    builder = GraphBuilder(PlantInfo(n_states=plant.n_states, n_inputs=plant.n_inputs, n_nodes=plant.n_nodes,
                                     state_node=plant.state_node, actuator_node=plant.actuator_node,
                                     A=plant.A, B=plant.B), provenance)
    real.lower(builder, maps, kept, True)
    graph = builder.build(provenance)
    return graph, real, kept, kept_own, dropped_own


def compile_part(shared: Shared, local: LocalPart, max_gain: float, folder: str | None):
    """Compile part p's halo, cut out its blocks (written as its shard when `folder` is given) and its
    facts (partition/facts.py). Returns the facts and, for the manifest, the shard's boundary rows."""
    graph, real, kept, kept_own, dropped_own = halo_graph(shared, local, max_gain)
    blocks, edges = part_tables(graph, local.owned_node, local.nodes, local.states, local.actuators,
                                shared.plant.n_states)
    facts = part_facts.part_facts(graph, local, real, kept, blocks, edges, shared.realization_check)
    facts = replace(facts, gains_kept=kept_own, gains_dropped=dropped_own)
    from mesocircuit.partition.causality import local_summary
    from mesocircuit.partition.shards import boundary_rows, write_part

    files = write_part(folder, local.p, blocks, edges) if folder is not None else None
    return facts, files, boundary_rows(local.p, edges), local_summary(blocks, edges)
