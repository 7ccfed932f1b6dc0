"""The causality pass's algebraic loops, part by part: a loop is a strongly connected component of
the delay-free connections (graph/loops.py counts one per component of the port graph; at block
level that is a component of more than one block, or one block feeding itself through a wire).

Each part finds its own components and, from the blocks where delay-free boundary links enter
(in-terminals) and leave (out-terminals), which out-terminals each in-terminal reaches without a
delay (`local_summary`). The client joins these small summaries with the boundary links into the
terminal graph: each of its components of two or more terminals is one loop across a boundary,
and a part's own component counts unless it lies on such a loop (`combine_loops`). The sum equals
the whole-graph count exactly."""

from __future__ import annotations

import networkx as nx
import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from mesocircuit.partition.tables import EXTERNAL

__all__ = ["local_summary", "combine_loops"]


def local_summary(blocks: dict, edges: dict) -> dict:
    nb = int(blocks["kind"].size)
    src, dst, through = edges["src"], edges["dst"], edges["through"].astype(bool)
    inner = (src >= 0) & (dst >= 0) & through
    adj = sp.csr_array((np.ones(int(inner.sum()), dtype=np.int8), (src[inner], dst[inner])), shape=(nb, nb))
    n_comp, label = csgraph.connected_components(adj, directed=True, connection="strong")
    size = np.bincount(label, minlength=n_comp)
    self_loop = np.zeros(n_comp, dtype=bool)
    sl = inner & (src == dst)
    self_loop[label[src[sl]]] = True
    nontrivial = np.flatnonzero((size > 1) | self_loop)
    inc = (src == EXTERNAL) & through
    exp = (dst == EXTERNAL) & through
    in_blocks = np.unique(dst[inc])
    out_blocks = np.unique(src[exp])
    out_label = set(label[out_blocks].tolist())
    reach = []
    reach_sets = {}
    for b in in_blocks.tolist():
        seen = csgraph.breadth_first_order(adj, b, directed=True, return_predecessors=False)
        labels = set(label[seen].tolist())
        reach_sets[int(label[b])] = reach_sets.get(int(label[b]), set()) | labels
        for t in labels & out_label:
            if t != label[b]:
                reach.append((int(label[b]), int(t)))
    # per own component: the in-terminals reaching it and the out-terminals it reaches
    on_paths = {}
    for x in nontrivial.tolist():
        a = [s for s, labels in reach_sets.items() if x in labels]
        seen = csgraph.breadth_first_order(adj, int(np.flatnonzero(label == x)[0]), directed=True,
                                           return_predecessors=False)
        b = sorted(set(label[seen].tolist()) & out_label)
        on_paths[int(x)] = (a, b)
    return {"label": label, "nontrivial": nontrivial.tolist(), "reach": reach, "on_paths": on_paths,
            "in_keys": edges["key"][inc], "in_label": label[dst[inc]],
            "out_keys": edges["key"][exp], "out_label": label[src[exp]]}


def combine_loops(summaries: list[dict]) -> dict:
    """{"n_loops", "local", "across": [[(part, component), ...], ...]} from the parts' summaries."""
    g = nx.DiGraph()
    out_end = {}
    for p, s in enumerate(summaries):
        for k, lab in zip(s["out_keys"].tolist(), s["out_label"].tolist()):
            out_end[k] = (p, lab)
        for a, b in s["reach"]:
            g.add_edge((p, a), (p, b))
    for p, s in enumerate(summaries):
        for k, lab in zip(s["in_keys"].tolist(), s["in_label"].tolist()):
            if k in out_end:
                g.add_edge(out_end[k], (p, lab))
    across = [sorted(c) for c in nx.strongly_connected_components(g) if len(c) > 1]
    comp_of = {v: i for i, c in enumerate(across) for v in c}
    local = 0
    for p, s in enumerate(summaries):
        for x in s["nontrivial"]:
            a, b = s["on_paths"][x]
            ca = {comp_of.get((p, t)) for t in a} - {None}
            cb = {comp_of.get((p, t)) for t in b} - {None}
            if not (ca & cb):
                local += 1
    return {"n_loops": local + len(across), "local": local, "across": across}
