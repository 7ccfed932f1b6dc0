"""Edits of a frozen SignalGraph that return a new frozen graph: removing blocks (e.g. the gains of a
pathway, for ablation experiments) together with everything that is left without a reader.

The input graph is never changed. Removing a gain cuts its input and output edges; a delay cell or
link that then feeds nothing, and an x-hat summer that then sums nothing, go too (repeatedly, so a
whole dead delay line disappears), so the memory and link counts of the result are those of the
ablated controller. Summers that lose some inputs keep the rest; an actuator summer that loses all
of them outputs 0 (the actuator stays wired to the plant).
"""

from __future__ import annotations

import numpy as np

from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import GraphBuilder, Role, SignalGraph
from mesocircuit.graph.kinds import Evaluation, Part, kind_is

__all__ = ["remove_blocks"]

_BLOCK_FIELDS = ("kind", "node", "role", "value", "index", "source", "k", "lag")
_EDGE_FIELDS = ("src", "src_port", "dst", "dst_port", "sign", "intent")



def remove_blocks(graph: SignalGraph, blocks) -> SignalGraph:
    """A new frozen graph without `blocks` (ids or a boolean mask over graph blocks), without their
    edges, and without the delay cells, links, gains and x-hat summers that are left unread or
    unfed. Block ids are renumbered (order kept); plant and provenance are carried over. Only gains, delays, links and summers may be removed: a
    sensor, actuator or the plant is part of the physical loop."""
    if not isinstance(graph, SignalGraph):
        raise InputError(f"remove_blocks needs a SignalGraph, got {type(graph).__name__}")
    drop = _as_mask(graph, blocks)
    physical = drop & ~kind_is(graph.kind, "part", Part.CONTROLLER)
    if np.any(physical):
        b = int(np.flatnonzero(physical)[0])
        raise InputError(f"{graph.block_name(b)} (block {b}) is a sensor, actuator or the plant; remove the "
                         f"gains that use it instead (an ablation cuts controller pathways, not the plant)")
    drop = _prune(graph, drop)
    keep = ~drop
    new_id = np.full(graph.n_blocks, -1, dtype=np.int64)
    new_id[keep] = np.arange(int(keep.sum()))
    edge_keep = keep[graph.src] & keep[graph.dst]
    builder = GraphBuilder(graph.plant, graph.provenance)
    builder.add_blocks(**{f: getattr(graph, f)[keep].copy() for f in _BLOCK_FIELDS})
    edges = {f: getattr(graph, f)[edge_keep].copy() for f in _EDGE_FIELDS}
    edges["src"] = new_id[edges["src"]]
    edges["dst"] = new_id[edges["dst"]]
    # summer ports are renumbered densely (in edge order); other ports keep their numbers
    summer_in = kind_is(graph.kind[graph.dst[edge_keep]], "evaluation", Evaluation.SUM)
    edges["dst_port"] = np.where(summer_in, -1, edges["dst_port"])
    builder.connect_many(**edges)
    return builder.build()


def _as_mask(graph: SignalGraph, blocks) -> np.ndarray:
    arr = np.asarray(blocks)
    if arr.dtype == bool:
        if arr.shape != (graph.n_blocks,):
            raise InputError(f"a block mask needs one entry per block ({graph.n_blocks}), got shape {arr.shape}")
        return arr.copy()
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise InputError(f"blocks must be integer ids or a boolean mask, got dtype {arr.dtype}")
    ids = arr.astype(np.int64).ravel()
    if ids.size and (ids.min() < 0 or ids.max() >= graph.n_blocks):
        bad = int(ids[(ids < 0) | (ids >= graph.n_blocks)][0])
        raise InputError(f"block id {bad} is out of range: the graph has blocks 0..{graph.n_blocks - 1}")
    mask = np.zeros(graph.n_blocks, dtype=bool)
    mask[ids] = True
    return mask


def _prune(graph: SignalGraph, drop: np.ndarray) -> np.ndarray:
    """Grow `drop` by every block left without a reader (gains, delays, links) or without an input
    (x-hat summers and the gains/delays/links they fed), until nothing changes."""
    drop = drop.copy()
    src, dst = graph.src.astype(np.int64), graph.dst.astype(np.int64)
    # carriers (gains, delays, links) exist only to pass a signal on: dead when nothing reads them or
    # nothing feeds them (each has exactly one input)
    prunable = kind_is(graph.kind, "carrier", True)
    xhat = kind_is(graph.kind, "evaluation", Evaluation.SUM) & (graph.role == Role.XHAT)
    single = prunable
    while True:
        live = ~drop[src] & ~drop[dst]
        readers = np.bincount(src[live], minlength=graph.n_blocks)
        feeders = np.bincount(dst[live], minlength=graph.n_blocks)
        dead = ~drop & ((prunable & (readers == 0)) | (xhat & (feeders == 0)) | (single & (feeders == 0)))
        if not np.any(dead):
            return drop
        drop |= dead
