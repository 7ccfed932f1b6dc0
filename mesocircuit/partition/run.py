"""`partitioned_compile`: synthesis, compile and the passes part by part on Dask, combined exactly.

Task graph (per part p; q ranges over the parts owning a node of p's H2 halo, tasks.py):

    solve[t]   = solve_task(shared, t)                    synthesis's batches of class representatives,
                                                           cut into P runs           (stays on a worker)
    local[p]   = local_part(shared, p, *solve[t])          p's halo maps, from the runs holding its halo's
                                                           representatives           (stays on a worker)
    cost[p]    = part_cost(shared, local[p])               -> client: a float
    maxg[p]    = local_max_gain(shared, local[p])          -> client: a float
    part[p]    = compile_part(shared, local[p], max(maxg), folder)
                                                           -> client: PartFacts and the shard's boundary rows
    loop[p]    = part_loop(shared, local[p], max(maxg))    p's columns of the implemented loop's D_k (stays on
                                                           a worker); partition/health.py reduces them to the
                                                           radius (Fourier modes, or a distributed bound)

The client holds the plant (sparse), the partition and the per-part facts; never a graph or maps.
The cluster: `client` given, or the one at `scheduler` (a Dask address, validated as for synthesis),
or a LocalCluster of `workers` processes with `memory_limit` each, shut down on return."""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Method
from mesocircuit.partition import shards as shard_io
from mesocircuit.partition.layout import Partition, node_adjacency, partition_nodes
from mesocircuit.partition.tasks import (Shared, compile_part, local_max_gain, local_part, part_cost, plan_solve,
                                         solve_task, solve_tasks_of)

__all__ = ["PartitionedResult", "partitioned_compile", "dask_client", "combine_facts"]


@dataclass(frozen=True, eq=False)
class PartitionedResult:
    """The whole graph's pass results, summed over the parts (see combine_facts), with the partition,
    the normalized cost and the per-part facts."""

    partition: Partition
    counts: dict
    parts: tuple
    boundary: dict
    h2_cost: float
    lqr_cost: float | None
    graph_dir: str | None = None
    health: str = ""
    notes: tuple = field(default=())
    health_report: object = None      # partition/health.py's PartitionedHealth

    @property
    def normalized_cost(self) -> float | None:
        return None if not self.lqr_cost else self.h2_cost / self.lqr_cost


@contextlib.contextmanager
def dask_client(client=None, scheduler: str | None = None, workers: int | None = None,
                memory_limit: str = "4GiB"):
    """The Dask client to run on (yields it; closes what it opened)."""
    if client is not None:
        yield client
        return
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        from mesocircuit.synthesis.problem import RunSettings

        RunSettings(scheduler=scheduler)      # the one address check (InputError with the expected form)
        try:
            c = Client(scheduler, timeout="10s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler} ({exc}); start one with "
                             f"'dask scheduler' or drop --scheduler to run on a local cluster") from None
        try:
            yield c
        finally:
            c.close()
        return
    n = max(1, int(workers or 2))
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, memory_limit=memory_limit,
                           dashboard_address=":0")
    try:
        c = Client(cluster, set_as_default=False)
        try:
            yield c
        finally:
            c.close()
    finally:
        cluster.close()


def shared_context(plant, problem, partitions: int, tol: float, realization: str | None,
                   realization_check: bool, share_identical: bool = True) -> Shared:
    """What the part tasks share, built as synthesis builds it (same weights, hop tables, classes,
    batch layout: the columns come out with synthesis's bits)."""
    from mesocircuit.synthesis.batched import batched_context
    from mesocircuit.synthesis.classes import column_classes
    from mesocircuit.synthesis.columns import ColumnContext
    from mesocircuit.synthesis.hops import locality_hops
    from mesocircuit.synthesis.weights import weight_matrices

    if problem.method not in (Method.SLS, Method.MDESIGN):
        raise InputError(f"the partitioned compile covers methods 'sls' and 'mdesign', not {problem.method!r}")
    if getattr(problem, "rfd", None) is not None or getattr(problem, "approx_locality", None) is not None:
        raise InputError("the partitioned compile does not cover rfd or approximate localization yet")
    Q, Ru = weight_matrices(plant, problem)
    radius = problem.radius(np.arange(problem.T + 1))
    rmax = radius.max()
    wide = locality_hops(plant, problem.directed, rmax + 1 if np.isfinite(rmax) else None)
    node_hops = wide
    if np.isfinite(rmax):
        node_hops = wide.copy()
        node_hops.data = np.where(node_hops.data - 1 <= rmax, node_hops.data, 0).astype(node_hops.data.dtype)
        node_hops.eliminate_zeros()
    ctx = ColumnContext.build(plant, problem, node_hops, Q, Ru)
    if share_identical and not problem.directed:
        classes = column_classes(plant, ctx.Q, ctx.Ru, float(ctx.radius_R.max()), wide)
    else:
        classes = column_classes(plant, ctx.Q, ctx.Ru, np.inf, wide)
    if not problem.directed:
        ctx = batched_context(ctx, plant, wide)
    adjacency = node_adjacency(plant.topology)
    batches, task_batches, task_of_rep = plan_solve(classes, ctx, partitions)
    return Shared(plant=plant, problem=problem, ctx=ctx, classes=classes, adjacency=adjacency,
                  partition=partition_nodes(adjacency, partitions), reach=float(rmax), tol=float(tol),
                  realization=realization, realization_check=bool(realization_check), batches=batches,
                  task_batches=task_batches, task_of_rep=task_of_rep)


def partitioned_compile(plant, problem, partitions: int, *, tol: float = 1e-10, realization: str | None = None,
                        client=None, scheduler: str | None = None, workers: int | None = None,
                        memory_limit: str = "4GiB", graph_dir=None, realization_check: bool = False,
                        lqr_reference: bool | None = None, check_health: bool = True) -> PartitionedResult:
    """Synthesize, compile and analyse `plant` / `problem` in `partitions` parts on Dask (module
    docstring); write the sharded graph folder when `graph_dir` is given."""
    from mesocircuit.realizations.compile import check_tol
    from mesocircuit.synthesis.lqr_fourier import lqr_reference as lqr_ref

    tol = check_tol(tol)
    shared = shared_context(plant, problem, partitions, tol, realization, realization_check)
    P = shared.partition.n_parts
    needs = [solve_tasks_of(shared, p) for p in range(P)]
    tmp = shard_io.temp_folder(Path(graph_dir)) if graph_dir is not None else None
    try:
        with dask_client(client, scheduler, workers, memory_limit) as c:
            sh = c.scatter(shared, broadcast=True, hash=False)   # a fresh key: an earlier run's release cannot race it
            solved = [c.submit(solve_task, sh, t, pure=False) for t in range(len(shared.task_batches))]
            local = [c.submit(local_part, sh, p, *[solved[t] for t in needs[p]], pure=False) for p in range(P)]
            costs = [c.submit(part_cost, sh, lp, pure=False) for lp in local]
            maxg = [c.submit(local_max_gain, sh, lp, pure=False) for lp in local]
            max_gain = float(max(c.gather(maxg)))
            h2 = math.fsum(c.gather(costs))
            del solved, costs, maxg
            out = c.gather([c.submit(compile_part, sh, lp, max_gain, None if tmp is None else str(tmp), pure=False)
                            for lp in local])
            health = _health(c, sh, shared, local, max_gain, check_health)
            del local
        from mesocircuit.partition.causality import combine_loops

        facts = [o[0] for o in out]
        counts = combine_facts(facts)
        boundary = shard_io.match_boundary([o[2] for o in out])
        loops = combine_loops([o[3] for o in out])
        counts["n_loops"] = loops["n_loops"]
        counts["loops_across"] = len(loops["across"])
        if tmp is not None:
            prov = {"method": str(problem.method), "horizon": int(problem.T), "locality": problem.locality,
                    "comm_speed": problem.comm_speed, "act_delay": problem.act_delay, "tol": tol,
                    "realization": realization}
            info = {"n_states": plant.n_states, "n_inputs": plant.n_inputs, "n_nodes": plant.n_nodes,
                    "state_node": plant.state_node.tolist(), "actuator_node": plant.actuator_node.tolist()}
            manifest = shard_io.manifest_of(info, prov, shared.partition, boundary, [o[1] for o in out],
                                            [(f.n_blocks, f.n_edges) for f in facts])
            shard_io.commit_folder(tmp, Path(graph_dir), manifest)
            tmp = None
    finally:
        if tmp is not None:     # anything before the one rename failed: no folder appears
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
    from mesocircuit.synthesis.weights import weight_matrices

    Q, Ru = weight_matrices(plant, problem)
    ref = lqr_ref(plant, Q, Ru, lqr_reference)
    return PartitionedResult(partition=shared.partition, counts=counts, parts=tuple(facts), boundary=boundary,
                             h2_cost=h2, lqr_cost=ref.cost, graph_dir=None if graph_dir is None else str(graph_dir),
                             health=health.text(), health_report=health)


def _health(c, sh, shared: Shared, local, max_gain: float, check: bool):
    """The implemented loop's health (partition/health.py) for the SLS realizations whose loop is psi's."""
    from mesocircuit.partition.health import PartitionedHealth, part_loop, partitioned_health

    if not check:
        return PartitionedHealth(None, 0.0, math.inf, False, "health of the implemented loop: not computed "
                                 "(check_health=False)")
    if shared.problem.method != Method.SLS or shared.realization not in (None, "patch", "wires", "broadcast"):
        return PartitionedHealth(None, 0.0, math.inf, False, "health of the implemented loop: the partitioned "
                                 "compile computes it for SLS's patch, wires and broadcast realizations; run "
                                 "`mesocircuit compile` on one machine for this one")
    loops = [c.submit(part_loop, sh, lp, max_gain, pure=False) for lp in local]
    return partitioned_health(c, loops, shared)


def combine_facts(facts) -> dict:
    """The whole graph's results from the parts': sums of counts, concatenations of per-node arrays
    (each node in exactly one part), maxima of errors."""
    def total(get):
        return int(sum(get(f) for f in facts))

    names = facts[0].class_counts.keys()
    out = {
        "blocks": total(lambda f: f.n_blocks), "edges": total(lambda f: f.n_edges),
        "classes": {name: total(lambda f, n=name: f.class_counts[n]) for name in names},
        "mismatched": total(lambda f: f.mismatched),
        "realized": {k: total(lambda f, k=k: f.realized[k]) for k in facts[0].realized},
        "realized_links": total(lambda f: f.realized_links),
        "allowed": {k: total(lambda f, k=k: f.allowed[k]) for k in facts[0].allowed},
        "allowed_links": total(lambda f: f.allowed_links),
        "cells_total": total(lambda f: f.cells_total), "link_elements": total(lambda f: f.link_elements),
        "signals_per_step": total(lambda f: f.signals_per_step),
        "n_unavailable": total(lambda f: f.n_unavailable), "n_lag_mismatch": total(lambda f: f.n_lag_mismatch),
        "gains_kept": total(lambda f: f.gains_kept), "gains_dropped": total(lambda f: f.gains_dropped),
        "tolerance_price": max(f.tolerance_price for f in facts),
    }
    out["memory_total"] = out["cells_total"] + out["link_elements"]
    nodes = np.concatenate([f.cells_per_node[0] for f in facts])
    cells = np.concatenate([f.cells_per_node[1] for f in facts])
    per_node = np.zeros(int(nodes.max(initial=-1)) + 1, dtype=np.int64)
    per_node[nodes] = cells
    out["cells_per_node"] = per_node
    src = np.concatenate([f.redundancy[0] for f in facts])
    cnt = np.concatenate([f.redundancy[1] for f in facts])
    red = np.zeros(int(src.max(initial=-1)) + 1, dtype=np.int64)
    np.add.at(red, src, cnt)
    out["redundancy"] = red
    if facts[0].per_k_R is not None:
        out["per_k_R"] = np.fmax.reduce([f.per_k_R for f in facts])
        out["per_k_M"] = np.fmax.reduce([f.per_k_M for f in facts])
        per_k = np.fmax(out["per_k_R"], out["per_k_M"])
        out["realization_max_error"] = float(np.nanmax(per_k)) if per_k.size else 0.0
    return out
