"""A whole SignalGraph cut into the same per-part tables the partitioned compile writes (to check
one against the other, or to run the partitioned passes on a graph built by hand)."""

from __future__ import annotations

import numpy as np

from mesocircuit.partition.causality import combine_loops, local_summary
from mesocircuit.partition.shards import boundary_rows, match_boundary
from mesocircuit.partition.tables import part_tables

__all__ = ["shard_graph", "partitioned_loops", "write_graph_dir"]


def shard_graph(graph, part_of: np.ndarray) -> tuple[list, dict]:
    """[(blocks, edges) per part], boundary links; `part_of[v]`: the part of node v."""
    part_of = np.asarray(part_of, dtype=np.int64)
    tables = [part_tables(graph, part_of == p) for p in range(int(part_of.max()) + 1)]
    return tables, match_boundary([boundary_rows(p, e) for p, (_, e) in enumerate(tables)])


def partitioned_loops(graph, part_of: np.ndarray) -> dict:
    """The causality pass's loop count, part by part (partition/causality.py)."""
    tables, _ = shard_graph(graph, part_of)
    return combine_loops([local_summary(b, e) for b, e in tables])


def write_graph_dir(graph, part_of: np.ndarray, folder) -> None:
    """Write a whole SignalGraph as a sharded graph folder cut by `part_of` (the layout the partitioned
    compile writes; the partition's order lists each part's nodes ascending)."""
    from pathlib import Path

    from mesocircuit.partition.layout import Partition
    from mesocircuit.partition.shards import commit_folder, manifest_of, temp_folder, write_part

    part_of = np.asarray(part_of, dtype=np.int64)
    tables, boundary = shard_graph(graph, part_of)
    order = np.argsort(part_of, kind="stable")
    starts = np.r_[0, np.cumsum(np.bincount(part_of, minlength=len(tables)))].astype(np.int64)
    partition = Partition(part_of=part_of, order=order, starts=starts)
    tmp = temp_folder(Path(folder))
    files = [write_part(str(tmp), p, b, e) for p, (b, e) in enumerate(tables)]
    prov = graph.provenance
    provenance = {"method": None if prov.method is None else str(prov.method), "horizon": prov.horizon,
                  "locality": prov.locality, "comm_speed": prov.comm_speed, "act_delay": prov.act_delay,
                  "tol": prov.tol, "realization": prov.realization}
    plant = graph.plant
    info = {"n_states": plant.n_states, "n_inputs": plant.n_inputs, "n_nodes": plant.n_nodes,
            "state_node": plant.state_node.tolist(), "actuator_node": plant.actuator_node.tolist()}
    counts = [(int(b["kind"].size), int(np.count_nonzero(e["dst"] != -1))) for b, e in tables]
    commit_folder(tmp, Path(folder), manifest_of(info, provenance, partition, boundary, files, counts))
