"""A whole SignalGraph cut into the same per-part tables the partitioned compile writes (to check
one against the other, or to run the partitioned passes on a graph built by hand)."""

from __future__ import annotations

import numpy as np

from mesocircuit.partition.causality import combine_loops, local_summary
from mesocircuit.partition.shards import boundary_rows, match_boundary
from mesocircuit.partition.tables import part_tables

__all__ = ["shard_graph", "partitioned_loops"]


def shard_graph(graph, part_of: np.ndarray) -> tuple[list, dict]:
    """[(blocks, edges) per part], boundary links; `part_of[v]`: the part of node v."""
    part_of = np.asarray(part_of, dtype=np.int64)
    tables = [part_tables(graph, part_of == p) for p in range(int(part_of.max()) + 1)]
    return tables, match_boundary([boundary_rows(p, e) for p, (_, e) in enumerate(tables)])


def partitioned_loops(graph, part_of: np.ndarray) -> dict:
    """The causality pass's loop count, part by part (partition/causality.py)."""
    tables, _ = shard_graph(graph, part_of)
    return combine_loops([local_summary(b, e) for b, e in tables])
