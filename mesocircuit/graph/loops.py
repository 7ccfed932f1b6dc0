"""The one algebraic-loop finder (port level, as conventions section 5 asks), and the evaluation
order it guards: the executors' schedule (`delay_free_schedule`) raises with the loops it finds,
and the causality pass reports them with advice.

Port graph: a vertex per output port (one per block; the plant's outputs are sources only) and per
input port (one per edge, since every input port receives exactly one wire). An edge per wire
(output -> input) and, for every block with direct feedthrough (latency 0, graph/kinds.py), an edge
from each of its inputs to its output. Unit delays, links of latency >= 1 and the plant contribute
no internal edge, so a cycle here is a loop of signals that depend on each other within one step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import concat_ranges, unique
from mesocircuit.core.errors import GraphError
from mesocircuit.graph.ir import SignalGraph

__all__ = ["PortLoop", "algebraic_loops", "delay_free_schedule", "port_graph"]


@dataclass(frozen=True)
class PortLoop:
    """One cycle of delay-free connections: `ports` in signal-flow order (readable names, starting
    at an output port), the `blocks` on it, their network `nodes`, and the number of ports in its
    strongly connected component (`component_size`)."""

    ports: tuple
    blocks: tuple
    nodes: tuple
    component_size: int


def port_graph(graph: SignalGraph) -> sp.csr_array:
    """Adjacency of the port graph: vertices 0..n_blocks-1 are output ports, n_blocks + e the input
    port edge e ends at."""
    nb, ne = graph.n_blocks, graph.n_edges
    src, dst = graph.src.astype(np.int64), graph.dst.astype(np.int64)
    inport = nb + np.arange(ne, dtype=np.int64)
    through = graph.has_feedthrough()[dst]
    rows = np.concatenate([src, inport[through]])
    cols = np.concatenate([inport, dst[through]])
    size = nb + ne
    return sp.csr_array((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(size, size))


def algebraic_loops(graph: SignalGraph, max_loops: int | None = 20) -> tuple[list[PortLoop], int]:
    """One cycle per strongly connected component of the port graph (at most `max_loops`, in the
    order of their first port), and the number of such components."""
    if not _delay_free_levels(graph)[1].size:
        # a port-graph cycle passes only through feedthrough blocks, so it is a cycle of the block
        # graph's delay-free edges: none left over by Kahn's levels, no loop (and no port graph to
        # build: at 10^5 nodes it has ~5 * 10^7 vertices)
        return [], 0
    from scipy.sparse import csgraph  # only for a graph with a delay-free loop: it loads scipy.linalg (~0.05 s)

    adj = port_graph(graph)
    n_comp, labels = csgraph.connected_components(adj, directed=True, connection="strong")
    sizes = np.bincount(labels, minlength=n_comp)
    cyclic = np.flatnonzero(sizes > 1)
    # report components in the order of their first port (block ids follow the compiler's node order)
    first_vertex = np.full(n_comp, adj.shape[0], dtype=np.int64)
    np.minimum.at(first_vertex, labels, np.arange(labels.size))
    cyclic = cyclic[np.argsort(first_vertex[cyclic], kind="stable")]
    loops = []
    for comp in cyclic[:max_loops]:
        verts = np.flatnonzero(labels == comp)
        sub = adj[verts][:, verts].tocoo()
        import networkx as nx  # only to walk a found loop: importing it costs every reader of the IR ~0.13 s

        g = nx.DiGraph()
        g.add_edges_from(zip(verts[sub.row].tolist(), verts[sub.col].tolist()))
        cycle = [u for u, _ in nx.find_cycle(g, source=int(verts[0]))]
        # start the report at an output port, so it reads block -> block
        first = next((i for i, u in enumerate(cycle) if u < graph.n_blocks), 0)
        cycle = cycle[first:] + cycle[:first]
        names, blocks = zip(*(_vertex_name(graph, u) for u in cycle))
        blocks = tuple(dict.fromkeys(int(b) for b in blocks))
        nodes = tuple(sorted({int(graph.node[b]) for b in blocks}))
        loops.append(PortLoop(ports=tuple(names), blocks=blocks, nodes=nodes, component_size=int(sizes[comp])))
    return loops, int(cyclic.size)


def _vertex_name(graph: SignalGraph, v: int) -> tuple[str, int]:
    nb = graph.n_blocks
    if v < nb:
        return graph.port_name(v, 0, True), v
    e = v - nb
    b = int(graph.dst[e])
    return graph.port_name(b, int(graph.dst_port[e]), False), b


def delay_free_schedule(graph: SignalGraph) -> list[np.ndarray]:
    """Topological levels of the feedthrough blocks over the delay-free edges: every block in level
    l reads only stored state, sources, and blocks of levels < l. Raises GraphError on an algebraic
    loop, naming it port by port (the exception's `cycle` holds the block ids)."""
    levels, left = _delay_free_levels(graph)
    if left.size:
        _raise_algebraic_loop(graph)
    return levels


def _delay_free_levels(graph: SignalGraph) -> tuple[list[np.ndarray], np.ndarray]:
    """Kahn's levels of the feedthrough blocks over the delay-free edges, and the feedthrough blocks
    no level reaches (those on or behind an algebraic loop)."""
    ft = graph.has_feedthrough()
    nb = graph.n_blocks
    src = graph.src.astype(np.int64)
    dst = graph.dst.astype(np.int64)
    inner = ft[src] & ft[dst]
    s, d = src[inner], dst[inner]
    adj = sp.csr_array((np.ones(s.size, dtype=np.int8), (s, d)), shape=(nb, nb))
    # counted on the CSR pattern, where parallel edges (one signal into two summer ports) are one entry
    indeg = np.bincount(adj.indices, minlength=nb)
    frontier = np.flatnonzero(ft & (indeg == 0))
    done = np.zeros(nb, dtype=bool)
    levels = []
    # Kahn's algorithm one whole level at a time: a handful of NumPy calls per level, not per block
    while frontier.size:
        levels.append(frontier)
        done[frontier] = True
        starts, ends = adj.indptr[frontier], adj.indptr[frontier + 1]
        succ = adj.indices[concat_ranges(starts, ends)].astype(np.int64)
        if succ.size == 0:
            break
        indeg -= np.bincount(succ, minlength=nb)
        cand = unique(succ)
        frontier = cand[indeg[cand] == 0]
    return levels, np.flatnonzero(ft & ~done)


def _raise_algebraic_loop(graph: SignalGraph):
    loops, count = algebraic_loops(graph, max_loops=1)
    loop = loops[0]
    more = f" (and {count - 1} more loop(s); mesocircuit.analysis.check_causality lists them)" if count > 1 else ""
    err = GraphError(
        f"algebraic loop: {len(loop.blocks)} blocks (nodes {list(loop.nodes)}) depend on each other within one "
        f"step, so no evaluation order exists{more}:\n  " + " -> ".join(loop.ports + loop.ports[:1])
        + "\n  break it with a unit delay (z^-1) or a link of latency >= 1 somewhere on the loop")
    err.cycle = loop.blocks
    raise err
