"""Structural facts every pass shares, derived from the wiring alone (never from `role` or `intent`):
which signal each delay/link/gain chain carries and at what lag, and reachability over the controller.

Single-input blocks (unit delays, links, gains) form chains hanging off a *root*: a summer, a sensor
or the plant. Following each chain upward with pointer doubling (O(log depth) array operations) gives,
per block, the root it carries, the lag it adds up (delays + link latencies), the link latency alone,
and the product of the gains on the way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import concat_ranges, unique
from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.graph.kinds import Evaluation, Part, Storage, kind_is

__all__ = ["Chains", "trace_chains", "controller_edges", "negative_inputs", "loop_summers", "reaches", "Reachability", "root_state",
           "check_maps"]


@dataclass(frozen=True, eq=False)
class Chains:
    """Per block b: `root[b]` (the block whose output signal b carries; b itself for roots, -1 when
    b sits on a cycle of single-input blocks), `lag[b]` (steps between the root's output and b's
    output), `link_latency[b]` (the part of lag spent in links), `gain[b]` (product of the gains on
    the chain, b included) and `links[b]` (number of links on the chain)."""

    root: np.ndarray
    lag: np.ndarray
    link_latency: np.ndarray
    gain: np.ndarray
    links: np.ndarray


def trace_chains(graph: SignalGraph) -> Chains:
    """The chains of `graph` (computed afresh: a pass that runs after another can take the first
    one's result as its `chains=` argument instead; analyze() does)."""
    nb = graph.n_blocks
    kind = graph.kind
    carrier = kind_is(kind, "carrier", True)     # delays, links, gains (graph/kinds.py)
    parent = np.arange(nb, dtype=np.int64)
    into = carrier[graph.dst]
    parent[graph.dst[into]] = graph.src[into]
    latency = graph.latency()
    lag = np.where(carrier, latency, 0).astype(np.int64)
    in_link = kind_is(kind, "storage", Storage.LINK)
    link_lat = np.where(in_link, latency, 0).astype(np.int64)
    links = in_link.astype(np.int64)
    gain = np.where(carrier, graph.coefficient(), 1.0)
    anc = parent
    # pointer doubling: after s rounds each block has summed its 2^s nearest ancestors
    for _ in range(max(1, int(np.ceil(np.log2(max(nb, 2))))) + 1):
        nxt = anc[anc]
        if np.array_equal(nxt, anc):
            break
        # roots point at themselves with neutral weights (lag 0, gain 1), so they add nothing
        lag = lag + lag[anc]
        link_lat = link_lat + link_lat[anc]
        links = links + links[anc]
        gain = gain * gain[anc]
        anc = nxt
    root = anc.copy()
    stuck = carrier[root]            # still pointing at a carrier: a cycle of delays/links/gains
    root[stuck] = -1
    return Chains(root=root, lag=lag, link_latency=link_lat, gain=gain, links=links)


def controller_edges(graph: SignalGraph) -> np.ndarray:
    """Edges touching no plant block."""
    plant = kind_is(graph.kind, "part", Part.PLANT)
    return ~plant[graph.src] & ~plant[graph.dst]


def negative_inputs(graph: SignalGraph) -> np.ndarray:
    """Controller edges entering a summer with sign -1: where a predictive loop closes."""
    return controller_edges(graph) & (graph.sign == -1) & kind_is(graph.kind[graph.dst], "evaluation", Evaluation.SUM)


def loop_summers(graph: SignalGraph) -> np.ndarray:
    """Boolean per block: a summer with a -1 input (the delta-hat summer of the SLS realization)."""
    mask = np.zeros(graph.n_blocks, dtype=bool)
    mask[graph.dst[negative_inputs(graph)]] = True
    return mask


def reaches(n_blocks: int, src: np.ndarray, dst: np.ndarray, targets: np.ndarray,
            reverse: bool = True) -> np.ndarray:
    """Blocks from which some target is reachable along src -> dst (reverse=True), or blocks
    reachable from some target (reverse=False)."""
    return Reachability(n_blocks, src, dst, reverse).of(targets)


class Reachability:
    """The edges src -> dst as CSR (reversed when `reverse`), built once, for breadth-first searches
    from several target sets: `of(targets)` is the boolean mask of blocks reached from them. The
    search is level-synchronous in NumPy on the int32 CSR arrays (csgraph would first copy the
    pattern to float64: ~0.5 GB per search at 10^5 nodes)."""

    def __init__(self, n_blocks: int, src: np.ndarray, dst: np.ndarray, reverse: bool = True):
        a, b = (dst, src) if reverse else (src, dst)
        self.n = n_blocks
        adj = sp.csr_array((np.ones(a.size, dtype=np.int8), (a, b)), shape=(n_blocks, n_blocks))
        self.indptr, self.indices = adj.indptr, adj.indices

    def of(self, targets: np.ndarray) -> np.ndarray:
        seen = np.zeros(self.n, dtype=bool)
        frontier = np.flatnonzero(targets) if targets.dtype == bool else unique(np.asarray(targets, dtype=np.int64))
        seen[frontier] = True
        while frontier.size:
            step = self.indices[concat_ranges(self.indptr[frontier], self.indptr[frontier + 1])]
            step = step[~seen[step]]
            seen[step] = True
            frontier = unique(step)
        return seen


def root_state(graph: SignalGraph, chains: Chains, blocks: np.ndarray) -> np.ndarray:
    """State index of the signal each block carries (its root's `index`), -1 when unknown."""
    root = chains.root[blocks]
    out = np.full(blocks.size, -1, dtype=np.int64)
    ok = root >= 0
    out[ok] = graph.index[root[ok]]
    return out


def check_maps(graph: SignalGraph, maps, what: str):
    """The closed-loop maps a pass was given, checked against the graph (same method and sizes).
    `maps` None raises InputError naming the pass (`what`): the maps travel beside the graph
    (CompiledController.maps), and a graph read from a file has none."""
    if maps is None:
        raise InputError(f"{what} needs the closed-loop maps the graph was compiled from (pass "
                         f"maps=compiled.maps); a graph read from a file carries none")
    for name in ("method", "n_states", "n_inputs"):
        theirs = getattr(maps, name, None)
        ours = getattr(graph, name)
        if theirs is None or (ours is not None and theirs != ours):
            raise InputError(f"{what}: the maps do not belong to this graph ({name} {theirs!r} vs the graph's "
                             f"{ours!r}); pass the maps it was compiled from")
    return maps
