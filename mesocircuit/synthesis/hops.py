"""Hop distances between network nodes, always from the topology (its undirected adjacency) or from the
plant's directed couplings, never from powers of A's pattern: the hop tables (hop + 1 stored, so hop 0 is
not a zero) that locality, the supports and the links read, and their lifts to state and actuator pairs."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.topology import graph_adjacency

if TYPE_CHECKING:
    import networkx as nx

__all__ = ["node_adjacency", "hop_table", "node_hops", "coupling_adjacency", "locality_hops", "receiver_hops",
           "transposed", "hops_within", "state_pairs"]


def node_adjacency(topology: nx.Graph) -> sp.csr_array:
    """The topology's undirected adjacency (n_nodes x n_nodes, int8 ones, no self-loops), in CSR (a plant's
    own is `plant.adjacency`, which needs no networkx graph)."""
    return graph_adjacency(topology)


def hop_table(topology: nx.Graph, radius: float | None) -> sp.csr_array:
    """Node-level hop distances within `radius` hops, stored as hop + 1 (so hop 0 is not a zero).

    Breadth-first by sparse frontier products; `radius=None` means the whole (component) graph.
    """
    return _breadth_first(node_adjacency(topology), topology.number_of_nodes(), radius)


def node_hops(plant: Plant, radius: float | None) -> sp.csr_array:
    """`hop_table` on the plant's topology, walked on `plant.adjacency` (no networkx graph is built)."""
    return _breadth_first(plant.adjacency, plant.n_nodes, radius)


def coupling_adjacency(plant: Plant) -> sp.csr_array:
    """The node graph of the plant's directed couplings: entry [u, v] = 1 (u != v) when a state of node u
    drives a state of node v, A[state of v, state of u] != 0 (the edge u -> v along which a disturbance at u
    reaches v, and SLSpy's d-localization propagates)."""
    A = sp.coo_array(plant.A)
    src, dst = plant.state_node[A.col], plant.state_node[A.row]
    cross = src != dst
    n = plant.n_nodes
    adj = sp.csr_array((np.ones(int(cross.sum()), dtype=np.int8), (src[cross], dst[cross])), shape=(n, n))
    adj.sum_duplicates()
    adj.data[:] = 1
    return adj


def locality_hops(plant: Plant, directed: bool, radius: float | None) -> sp.csr_array:
    """The hop table locality counts with, hop + 1 stored within `radius` hops: row u holds the nodes a
    disturbance at node u may reach and their hops. Undirected: hop_table on the topology (symmetric).
    Directed: along `coupling_adjacency` (entry [u, v] is the hop u -> v; its transpose [v, u] is what
    a support R(k)[i, j] or a link j -> i reads as [receiver, source])."""
    if not directed:
        return node_hops(plant, radius)
    return _breadth_first(coupling_adjacency(plant), plant.n_nodes, radius)


def receiver_hops(plant: Plant, directed: bool, radius: float | None) -> sp.csr_array:
    """`locality_hops` indexed [receiver node, source node]: the hop of a support entry R(k)[i, j] (row i's
    node, column j's node) or of a link carrying node j's signal to node i. The same table when undirected."""
    table = locality_hops(plant, directed, radius)
    return transposed(table) if directed else table


def transposed(table: sp.csr_array) -> sp.csr_array:
    """A hop table's transpose as sorted CSR (directed tables: [source, receiver] <-> [receiver, source])."""
    out = sp.csr_array(table.T)
    out.sort_indices()
    return out


def hops_within(table: sp.csr_array, radius: float) -> sp.csr_array:
    """The part of a hop table (hop + 1 stored) with hop <= radius (all of it for an infinite radius)."""
    if not np.isfinite(radius):
        return table
    out = table.copy()
    out.data = np.where(out.data - 1 <= radius, out.data, 0).astype(out.data.dtype)
    out.eliminate_zeros()
    return out



def state_pairs(node_hops: sp.csr_array, row_nodes: np.ndarray, col_nodes: np.ndarray,
                full: bool = False) -> sp.csr_array:
    """Hop table (hop + 1) lifted from node pairs to (state|actuator, state) pairs: `row_nodes[i]` and
    `col_nodes[j]` the nodes of row i and column j (`full`: every pair allowed, as LQR's maps)."""
    table = sp.csr_array(node_hops[row_nodes][:, col_nodes])
    if full:
        # LQR: every pair is allowed; pairs in different components get hop 'inf' stored as a large value
        dense = table.toarray()
        dense[dense == 0] = np.iinfo(np.int32).max
        table = sp.csr_array(dense)
    table.sort_indices()
    return table


def _breadth_first(adjacency: sp.csr_array, n: int, radius: float | None) -> sp.csr_array:
    """Hop + 1 from every row node along adjacency[u, v] (u -> v), within `radius` hops (None: all)."""
    adj = adjacency.astype(bool)
    # any radius of n hops or more reaches the whole component (a huge int is no float: compare first)
    limit = int(radius) if radius is not None and radius < n else n
    visited = sp.identity(n, dtype=bool, format="csr")
    frontier = visited.copy()
    table = sp.identity(n, dtype=np.int32, format="csr")  # hop 0 stored as 1
    for hop in range(1, limit + 1):
        reached = (frontier @ adj).astype(bool)
        new = (reached.astype(np.int8) - reached.multiply(visited).astype(np.int8)).astype(bool)
        new.eliminate_zeros()
        if new.nnz == 0:
            break
        table = table + new.astype(np.int32) * (hop + 1)
        visited = (visited + new).astype(bool)
        frontier = new
    table = sp.csr_array(table)
    table.sort_indices()
    return table
