"""Causality (conventions section 5): algebraic loops on the port-level delay-free graph (found by
graph/loops.py, the finder the executors' schedule uses too), reported with advice, and gains that
read a lag their link cannot yet deliver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesocircuit.analysis.structure import Chains, trace_chains
from mesocircuit.graph.ir import Role, SignalGraph
from mesocircuit.graph.kinds import Storage, ValueKind, kind_is
from mesocircuit.graph.loops import algebraic_loops

__all__ = ["CausalityReport", "AlgebraicLoop", "UnavailableRead", "LagMismatch", "check_causality"]

@dataclass(frozen=True)
class AlgebraicLoop:
    """One cycle of delay-free connections: `ports` in order (readable names), the `blocks` and
    network `nodes` involved, the number of ports in its strongly connected component, and advice."""

    ports: tuple
    blocks: tuple
    nodes: tuple
    component_size: int
    advice: str

    def __str__(self) -> str:
        return (f"algebraic loop through nodes {list(self.nodes)}: " + " -> ".join(self.ports)
                + f" -> {self.ports[0]}; {self.advice}")


@dataclass(frozen=True)
class UnavailableRead:
    """A gain that reads `lag` steps back a signal from `source_node` that reaches `reader_node`
    only after `latency` steps (lag < latency: the information is not there yet)."""

    gain: int
    name: str
    source_node: int
    reader_node: int
    lag: int
    latency: int

    def __str__(self) -> str:
        return (f"unavailable information: {self.name} at node {self.reader_node} reads node "
                f"{self.source_node}'s signal at lag {self.lag}, but its link delivers it only after "
                f"{self.latency} step(s) (latency {self.latency}); read lag >= {self.latency}")


@dataclass(frozen=True)
class LagMismatch:
    """A gain whose recorded `lag` differs from the lag its wiring actually gives it (`structural`)."""

    gain: int
    name: str
    source_node: int
    reader_node: int
    lag: int
    structural: int

    def __str__(self) -> str:
        return (f"lag mismatch: {self.name} at node {self.reader_node} records lag {self.lag} of node "
                f"{self.source_node}'s signal, but its input path delays it by {self.structural} step(s)")


@dataclass(frozen=True, eq=False)
class CausalityReport:
    """`ok` when there is no algebraic loop, no unavailable read and no lag mismatch. `loops` holds
    one cycle per strongly connected component (at most `max_loops`; `n_loops` counts them all)."""

    ok: bool
    loops: tuple
    unavailable: tuple
    lag_mismatch: tuple
    n_loops: int
    n_unavailable: int
    n_lag_mismatch: int

    @property
    def violations(self) -> list:
        return [str(v) for v in (*self.loops, *self.unavailable, *self.lag_mismatch)]

    @property
    def n_violations(self) -> int:
        return self.n_loops + self.n_unavailable + self.n_lag_mismatch

    def summary(self) -> str:
        """The header line: every kind of violation, counted."""
        if self.ok:
            return "ok: no algebraic loop, every gain reads a lag its link delivers"
        return (f"VIOLATED ({self.n_loops} algebraic loop(s), {self.n_unavailable} unavailable read(s), "
                f"{self.n_lag_mismatch} lag mismatch(es))")


def check_causality(graph: SignalGraph, max_loops: int | None = None, max_reads: int | None = None, *,
                    chains: Chains | None = None) -> CausalityReport:
    """Algebraic loops and lag checks, every one of them unless `max_loops` / `max_reads` cap the
    lists (the counts always count all); `chains`: trace_chains(graph), if already computed."""
    chains = trace_chains(graph) if chains is None else chains
    loops, n_loops = _algebraic_loops(graph, max_loops, chains)
    unavailable, mismatch, n_unavail, n_mismatch = _lag_checks(graph, max_reads, chains)
    return CausalityReport(ok=not (n_loops or n_unavail or n_mismatch), loops=tuple(loops),
                           unavailable=tuple(unavailable), lag_mismatch=tuple(mismatch), n_loops=n_loops,
                           n_unavailable=n_unavail, n_lag_mismatch=n_mismatch)


def _algebraic_loops(graph: SignalGraph, max_loops: int, chains: Chains) -> tuple[list, int]:
    found, count = algebraic_loops(graph, max_loops)
    loops = [AlgebraicLoop(ports=loop.ports, blocks=loop.blocks, nodes=loop.nodes, component_size=loop.component_size,
                           advice=_advice(graph, loop.blocks, chains)) for loop in found]
    return loops, count


def _advice(graph: SignalGraph, blocks: tuple, chains: Chains) -> str:
    """Advice for one loop, from what closes it: a gain wired delay-free although it records a lag
    (a wrong wire), a latency-0 link, an R(1) term in x-hat, another lag-0 gain, or no gain at all."""
    b = np.asarray(blocks, dtype=np.int64)
    kind = graph.kind[b]
    gains = b[kind_is(kind, "value", ValueKind.GAIN)]
    links = b[kind_is(kind, "storage", Storage.LINK) & (graph.latency()[b] < 1)]
    names = lambda ids: ", ".join(graph.block_name(i) for i in ids[:3]) + (" ..." if ids.size > 3 else "")  # noqa: E731
    miswired = gains[graph.lag[gains] > chains.lag[gains]]
    if miswired.size:
        g = int(miswired[0])
        return (f"wrong wire: {names(miswired)} records lag {int(graph.lag[g])} but is wired with no delay from "
                f"its signal; connect it to the lag-{int(graph.lag[g])} cell of its delay line")
    if links.size:
        return (f"the link {names(links)} has latency 0 (one hop with c = 1, a = 0 arrives in the same step), and "
                f"{names(gains) or 'the loop'} reads it at lag 0; give the link a latency >= 1, or read it at "
                f"lag >= 1")
    r1 = gains[(graph.role[gains] == Role.R_GAIN) & (graph.k[gains] == 1)]
    if r1.size:
        return (f"drop R(1) ({names(r1)}) from the predictive path: it cancels in zR - I, so x-hat may only use "
                f"delta-hat at lags >= 1")
    if gains.size:
        return (f"{names(gains)} reads its input in the same step (lag 0) on a delay-free path; insert a unit "
                f"delay (z^-1) before it or read it at lag >= 1")
    first = int(b[0])
    return (f"wrong wire: the loop holds no gain, delay or link (starting at {graph.block_name(first)}); remove the "
            f"wire that feeds a block's output back into its own input")


def _lag_checks(graph: SignalGraph, max_reads: int, chains: Chains):
    gains = np.flatnonzero(kind_is(graph.kind, "value", ValueKind.GAIN) & (chains.root >= 0) & (graph.lag >= 0))
    recorded = graph.lag[gains].astype(np.int64)
    structural = chains.lag[gains]
    latency = chains.link_latency[gains]
    root = chains.root[gains]
    early = recorded < latency
    differs = (recorded != structural) & ~early
    unavailable = [UnavailableRead(gain=int(g), name=graph.block_name(g), source_node=int(graph.node[r]),
                                   reader_node=int(graph.node[g]), lag=int(lg), latency=int(lat))
                   for g, r, lg, lat in zip(gains[early][:max_reads], root[early][:max_reads],
                                            recorded[early][:max_reads], latency[early][:max_reads])]
    mismatch = [LagMismatch(gain=int(g), name=graph.block_name(g), source_node=int(graph.node[r]),
                            reader_node=int(graph.node[g]), lag=int(lg), structural=int(st))
                for g, r, lg, st in zip(gains[differs][:max_reads], root[differs][:max_reads],
                                        recorded[differs][:max_reads], structural[differs][:max_reads])]
    return unavailable, mismatch, int(early.sum()), int(differs.sum())
