"""A plant's node graph held without networkx: `NodeEdges` (the nodes 0..N-1 and an edge array), which the
built-in families (ring, chain, grid) give and `Plant.topology` turns into a networkx graph on first read;
and the undirected node adjacency the hop tables walk, from an edge array or from a networkx graph."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

if TYPE_CHECKING:
    import networkx as nx

__all__ = ["NodeEdges", "edge_adjacency", "graph_adjacency", "ring_edges", "path_edges", "grid_edges"]


@dataclass(frozen=True, eq=False)
class NodeEdges:
    """An undirected graph on the nodes 0..n_nodes-1 as a (k, 2) edge array, in the order the edges are
    added to a networkx graph (`to_networkx`), so the graph built later is the one a generator such as
    ``networkx.cycle_graph`` gives: the same nodes, edges and neighbour order."""

    n_nodes: int
    edges: np.ndarray

    def __post_init__(self):
        edges = np.array(self.edges, dtype=np.int64).reshape(-1, 2)
        if self.n_nodes < 1 or (edges.size and (edges.min() < 0 or edges.max() >= self.n_nodes)):
            raise ValueError(f"NodeEdges: edges must join nodes 0..{self.n_nodes - 1}")
        edges.setflags(write=False)
        object.__setattr__(self, "edges", edges)

    def adjacency(self) -> sp.csr_array:
        """The undirected adjacency (n_nodes x n_nodes, int8 ones, no self-loops), in CSR."""
        return edge_adjacency(self.edges, self.n_nodes)

    def to_networkx(self) -> nx.Graph:
        """The networkx graph: nodes 0..n_nodes-1 in order, then the edges in order."""
        import networkx as nx

        graph = nx.Graph()
        graph.add_nodes_from(range(self.n_nodes))
        graph.add_edges_from(self.edges.tolist())
        return graph


def edge_adjacency(edges: np.ndarray, n_nodes: int) -> sp.csr_array:
    """The undirected adjacency of a (k, 2) edge array on 0..n_nodes-1 (int8 ones, self-loops left out)."""
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    edges = edges[edges[:, 0] != edges[:, 1]]
    rows = np.concatenate([edges[:, 0], edges[:, 1]])
    cols = np.concatenate([edges[:, 1], edges[:, 0]])
    adj = sp.csr_array((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(n_nodes, n_nodes))
    adj.sum_duplicates()
    adj.data[:] = 1
    return adj


def graph_adjacency(graph: nx.Graph) -> sp.csr_array:
    """`edge_adjacency` of a networkx graph on the nodes 0..N-1."""
    edges = np.array([(u, v) for u, v in graph.edges if u != v], dtype=np.int64).reshape(-1, 2)
    return edge_adjacency(edges, graph.number_of_nodes())


def ring_edges(n: int) -> NodeEdges:
    """The cycle on n nodes: edges (0, 1), (1, 2), ..., (n-1, 0), as ``networkx.cycle_graph(n)`` adds them."""
    nodes = np.arange(n)
    return NodeEdges(n, np.stack([nodes, np.roll(nodes, -1)], axis=1))


def path_edges(n: int) -> NodeEdges:
    """The path on n nodes: edges (0, 1), ..., (n-2, n-1), as ``networkx.path_graph(n)`` adds them."""
    nodes = np.arange(n)
    return NodeEdges(n, np.stack([nodes[:-1], nodes[1:]], axis=1))


def grid_edges(rows: int, cols: int, periodic: bool = False) -> NodeEdges:
    """The grid with node r*cols + c (the order networkx's sorted relabeling of ``grid_2d_graph`` gives):
    the row edges, then the column edges; `periodic` adds the edges (r, cols-1)-(r, 0) and
    (rows-1, c)-(0, c)."""
    index = np.arange(rows * cols).reshape(rows, cols)
    pairs = [(index[:, :-1], index[:, 1:]), (index[:-1, :], index[1:, :])]
    if periodic:
        pairs += [(index[:, -1:], index[:, :1]), (index[-1:, :], index[:1, :])]
    return NodeEdges(rows * cols, np.concatenate([np.stack([u.ravel(), v.ravel()], axis=1) for u, v in pairs]))
