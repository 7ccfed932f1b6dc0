"""The node partition (contiguous runs of a reverse Cuthill-McKee order) and each part's halos.

Why reverse Cuthill-McKee (scipy.sparse.csgraph): it is a breadth-first level order from a
pseudo-peripheral node that keeps every node's neighbours close in the order (small bandwidth), so a
run of consecutive positions is a connected-looking slab whose boundary is about one BFS level: on a
chain it is the chain, on a grid diagonal wavefronts, on a ring two arcs growing from one start. It
needs no extra package, is deterministic, O(edges), and a part's halo of radius r only reaches the
parts r levels away. A graph partitioner (METIS) would cut fewer links on irregular graphs; nothing
here depends on the cut being small except the halo's size.

A part owns the states and actuators of its nodes. Its halo of radius r is every node within r hops
(undirected topology, which contains the directed couplings' paths): r = the largest support radius
for the reads its blocks make (H1), 2 r for the facts about its sources (H2, see tasks.py)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from mesocircuit.core.errors import InputError

__all__ = ["Partition", "partition_nodes", "node_adjacency", "within"]


@dataclass(frozen=True, eq=False)
class Partition:
    """`part_of[v]`: the part of node v; `order`: the node order whose consecutive runs are the parts;
    `starts[p]`: where part p's run starts in `order` (len P + 1)."""

    part_of: np.ndarray
    order: np.ndarray
    starts: np.ndarray

    @property
    def n_parts(self) -> int:
        return int(self.starts.size - 1)

    def nodes(self, p: int) -> np.ndarray:
        """Part p's nodes, ascending."""
        return np.sort(self.order[self.starts[p]:self.starts[p + 1]])


def node_adjacency(topology) -> sp.csr_array:
    """Symmetric 0/1 CSR adjacency of a networkx topology on 0..N-1 (no self loops)."""
    n = topology.number_of_nodes()
    edges = np.array([(u, v) for u, v in topology.edges() if u != v], dtype=np.int64).reshape(-1, 2)
    rows = np.r_[edges[:, 0], edges[:, 1]]
    cols = np.r_[edges[:, 1], edges[:, 0]]
    adj = sp.csr_array((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(n, n))
    adj.sum_duplicates()
    adj.data[:] = 1
    return adj


def partition_nodes(adjacency: sp.csr_array, parts: int) -> Partition:
    """`parts` contiguous runs of the reverse Cuthill-McKee order, of equal node counts (to one)."""
    n = adjacency.shape[0]
    if isinstance(parts, bool) or not isinstance(parts, (int, np.integer)) or parts < 1:
        raise InputError(f"partitions must be a positive integer, got {parts!r}")
    if parts > n:
        raise InputError(f"partitions = {parts} is more than the {n} nodes; use at most {n}")
    order = np.asarray(reverse_cuthill_mckee(sp.csr_matrix(adjacency), symmetric_mode=True), dtype=np.int64)
    starts = (np.arange(parts + 1, dtype=np.int64) * n) // parts
    part_of = np.empty(n, dtype=np.int64)
    part_of[order] = np.repeat(np.arange(parts), np.diff(starts))
    return Partition(part_of=part_of, order=order, starts=starts)


def within(adjacency: sp.csr_array, nodes: np.ndarray, radius: float) -> np.ndarray:
    """Every node within `radius` hops of `nodes` (ascending; all nodes for an infinite radius)."""
    n = adjacency.shape[0]
    if not np.isfinite(radius):
        return np.arange(n)
    seen = np.zeros(n, dtype=bool)
    seen[nodes] = True
    frontier = np.asarray(nodes, dtype=np.int64)
    for _ in range(int(radius)):
        if frontier.size == 0:
            break
        nxt = adjacency[frontier].indices if frontier.size else np.zeros(0, dtype=np.int64)
        nxt = np.unique(nxt)
        nxt = nxt[~seen[nxt]]
        seen[nxt] = True
        frontier = nxt
    return np.flatnonzero(seen)
