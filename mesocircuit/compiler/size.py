"""Up-front size estimate of a compiled graph, so that a problem too big for this machine is
refused before synthesis starts (with the estimate and how to shrink it)."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from mesocircuit.errors import SizeError
from mesocircuit.synthesis.plant import Plant, hop_table
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["SizeEstimate", "estimate_size", "check_size", "available_memory"]

# bytes per block and per edge in the IR, plus the working memory of construction and analysis
# (measured on the 2000-node ring: peak traced memory is about 6x the final IR arrays)
_BLOCK_BYTES = 27
_EDGE_BYTES = 22
_WORKING_FACTOR = 8.0


@dataclass(frozen=True)
class SizeEstimate:
    support_entries: int   # R and M entries the supports allow (upper bound on gains)
    blocks: int
    edges: int
    bytes: int

    def describe(self) -> str:
        return (f"~{self.support_entries:,} support entries -> ~{self.blocks:,} blocks and ~{self.edges:,} "
                f"edges, ~{self.bytes / 2**30:.2f} GiB to synthesize, compile and analyse")


def available_memory() -> int:
    """Bytes of memory available now (MemAvailable), or physical memory if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def _neighbourhood_sizes(plant: Plant, radius: float) -> np.ndarray:
    """Per node, how many nodes lie within `radius` hops (capped BFS on the topology)."""
    if not np.isfinite(radius):
        return np.full(plant.n_nodes, plant.n_nodes, dtype=np.int64)
    table = hop_table(plant.topology, radius)
    return np.diff(table.indptr).astype(np.int64)


def estimate_size(plant: Plant, problem: SynthesisProblem) -> SizeEstimate:
    """Upper-bound estimate from the supports alone (before any solve)."""
    T = problem.T
    n, m, nodes = plant.n_states, plant.n_inputs, plant.n_nodes
    per_state = n / nodes
    per_act = m / nodes
    if problem.method == "lqr":
        entries = m * n
        blocks = entries + n + 2 * m + entries
        edges = 2 * entries + 2 * n + 2 * m
        return SizeEstimate(int(entries), int(blocks), int(edges),
                            int(_WORKING_FACTOR * (blocks * _BLOCK_BYTES + edges * _EDGE_BYTES) + 16 * n * n))
    radius = problem.radius(np.arange(T + 1))
    dmax = float(radius.max())
    reach = _neighbourhood_sizes(plant, dmax).astype(float)
    pairs = float(reach.sum())                          # (reader node, source node) pairs
    entries = pairs * T * per_state * (per_state + per_act)
    cells = pairs * per_state * T                       # at most one cell per lag per line
    blocks = entries + cells + 4 * n + 2 * m + pairs * per_state
    edges = 2 * entries + cells + 4 * n + 2 * m + 2 * pairs * per_state
    working = _WORKING_FACTOR * (blocks * _BLOCK_BYTES + edges * _EDGE_BYTES)
    return SizeEstimate(int(entries), int(blocks), int(edges), int(working))


def check_size(plant: Plant, problem: SynthesisProblem, limit: int | None = None) -> SizeEstimate:
    """Raise SizeError when the estimate exceeds `limit` bytes (default: memory available now)."""
    est = estimate_size(plant, problem)
    limit = available_memory() if limit is None else int(limit)
    if est.bytes > limit:
        hints = []
        if problem.locality is None:
            hints.append("set a locality bound (e.g. locality = 2)")
        else:
            hints.append(f"lower the locality (now {problem.locality})")
        hints.append(f"shorten the horizon (now T = {problem.T})")
        hints.append("or split the network")
        raise SizeError(f"this problem is too large for the memory available: {est.describe()}, but only "
                        f"{limit / 2**30:.2f} GiB is available; {', '.join(hints)}")
    return est
