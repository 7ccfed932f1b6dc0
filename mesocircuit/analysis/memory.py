"""Memory of the realization (conventions section 5): delay cells per node, delay elements in links,
how many nodes store each source signal, and each node's memory patch (which source at which lag).

Node i holds source j from lag latency_ij + 1 up to the largest lag it reads; the value at lag
latency_ij arrives this step (straight from the link, or from the delta-hat summer at its own node).
Everything is read from the wiring: a cell's source and lag come from tracing its delay chain. Where a
latency counts is the kind table's `storage`: unit delays are cells, links and the sensing delay (SENSE,
whose s steps sit in the wire from a sensor to its own node's controller) are link delay elements; only
links between two nodes count as signals sent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesocircuit.analysis.structure import Chains, root_state, trace_chains
from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.graph.kinds import Storage, ValueKind, kind_is

__all__ = ["MemoryReport", "MemoryPatch", "memory", "memory_patch"]


@dataclass(frozen=True, eq=False)
class MemoryPatch:
    """Node `node`'s memory: rows are the source states in `sources`, columns the lags in `lags`
    (0 .. largest lag read). `held[s, l]`: a delay cell at the node holds source s at lag l.
    `read[s, l]`: a gain at the node reads it. `latency[s]`: the link latency for source s (0 at its
    own node), so held runs over lags latency + 1 .. max lag read."""

    node: int
    sources: np.ndarray
    lags: np.ndarray
    held: np.ndarray
    read: np.ndarray
    latency: np.ndarray


@dataclass(frozen=True, eq=False)
class MemoryReport:
    """`cells_per_node[i]`: delay cells at node i; `link_latency[l]` (with `link_block`,
    `link_reader`, `link_source`): delay elements inside each link; `cells_total`,
    `link_elements`, `total` = both; `redundancy[j]`: nodes that store source j (hold a cell of it or
    read it at a tap). Per cell (`cell_node`, `cell_source`, `cell_lag`) and per read (`read_node`,
    `read_source`, `read_lag`, `read_latency`) arrays back `patch(node)`. `link_from[l]`: the node
    where link l's signal is made (its chain's root), so `signals_per_step` counts the links between
    nodes and `max_signals_per_link` the most on one pair of nodes."""

    cells_per_node: np.ndarray
    link_block: np.ndarray
    link_reader: np.ndarray
    link_source: np.ndarray
    link_latency: np.ndarray
    cells_total: int
    link_elements: int
    total: int
    redundancy: np.ndarray
    cell_node: np.ndarray
    cell_source: np.ndarray
    cell_lag: np.ndarray
    read_node: np.ndarray
    read_source: np.ndarray
    read_lag: np.ndarray
    read_latency: np.ndarray
    link_from: np.ndarray | None = None

    @property
    def between_nodes(self) -> np.ndarray:
        """Per link: does it join two nodes (a sensing-delay element stays inside its node)?"""
        return self.link_from != self.link_reader

    @property
    def signals_per_step(self) -> int:
        """Signals sent between nodes each step: one per link between nodes (conventions section 8)."""
        return int(np.count_nonzero(self.between_nodes))

    @property
    def max_signals_per_link(self) -> int:
        """The most signals one (source node, reader node) pair carries per step."""
        cross = self.between_nodes
        if not np.any(cross):
            return 0
        pairs = self.link_from[cross].astype(np.int64) * self.n_nodes + self.link_reader[cross]
        return int(np.unique(pairs, return_counts=True)[1].max())

    @property
    def n_nodes(self) -> int:
        return int(self.cells_per_node.size)

    def patch(self, node: int) -> MemoryPatch:
        """The memory patch of one node (see MemoryPatch)."""
        if not (0 <= int(node) < self.n_nodes):
            raise InputError(f"node {node} is out of range; the graph has nodes 0..{self.n_nodes - 1}")
        node = int(node)
        c = self.cell_node == node
        r = self.read_node == node
        sources = unique(np.concatenate([self.cell_source[c], self.read_source[r]]))
        max_lag = int(max(self.cell_lag[c].max(initial=0), self.read_lag[r].max(initial=0)))
        lags = np.arange(max_lag + 1)
        held = np.zeros((sources.size, lags.size), dtype=bool)
        read = np.zeros_like(held)
        held[np.searchsorted(sources, self.cell_source[c]), self.cell_lag[c]] = True
        read[np.searchsorted(sources, self.read_source[r]), self.read_lag[r]] = True
        latency = np.zeros(sources.size, dtype=np.int64)
        latency[np.searchsorted(sources, self.read_source[r])] = self.read_latency[r]
        return MemoryPatch(node=node, sources=sources, lags=lags, held=held, read=read, latency=latency)


def memory(graph: SignalGraph, *, chains: Chains | None = None) -> MemoryReport:
    """Memory of the realization; `chains`: trace_chains(graph), if already computed."""
    chains = trace_chains(graph) if chains is None else chains
    kind, node = graph.kind, graph.node
    n_nodes, n_states = graph.n_nodes, graph.n_states
    cells = np.flatnonzero(kind_is(kind, "storage", Storage.CELL))
    links = np.flatnonzero(kind_is(kind, "storage", Storage.LINK))
    gains = np.flatnonzero(kind_is(kind, "value", ValueKind.GAIN))
    cell_ok = chains.root[cells] >= 0
    cells = cells[cell_ok]
    cell_node = node[cells].astype(np.int64)
    cell_source = root_state(graph, chains, cells)
    cell_lag = chains.lag[cells]
    gain_ok = chains.root[gains] >= 0
    gains = gains[gain_ok]
    read_node = node[gains].astype(np.int64)
    read_source = root_state(graph, chains, gains)
    read_lag = chains.lag[gains]
    read_latency = chains.link_latency[gains]
    link_latency = graph.latency()[links]
    cells_per_node = np.bincount(cell_node, minlength=n_nodes)
    # redundancy: distinct (node, source) pairs among cells and reads, counted per source
    keys = unique(np.concatenate([cell_source * n_nodes + cell_node, read_source * n_nodes + read_node]))
    keys = keys[keys >= 0]
    redundancy = np.bincount(keys // n_nodes, minlength=n_states)
    cells_total = int(cells.size)
    link_elements = int(link_latency.sum())
    link_root = chains.root[links]
    link_from = np.where(link_root >= 0, node[np.maximum(link_root, 0)], -1).astype(np.int64)
    arrays = dict(cells_per_node=cells_per_node, link_block=links, link_reader=node[links].astype(np.int64),
                  link_from=link_from,
                  link_source=root_state(graph, chains, links), link_latency=link_latency,
                  redundancy=redundancy, cell_node=cell_node, cell_source=cell_source, cell_lag=cell_lag,
                  read_node=read_node, read_source=read_source, read_lag=read_lag, read_latency=read_latency)
    for arr in arrays.values():
        arr.setflags(write=False)
    return MemoryReport(cells_total=cells_total, link_elements=link_elements,
                        total=cells_total + link_elements, **arrays)


def memory_patch(graph: SignalGraph, node: int) -> MemoryPatch:
    """The memory patch of `node` (for one node of a large graph, prefer memory(graph).patch(node))."""
    return memory(graph).patch(node)
