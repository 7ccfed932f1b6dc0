"""How a graph's blocks read at their nodes, for the C backend: the fold of single-input feedthrough
blocks into coefficient x root, each node's states, delay lines and inbox slots, and the terms
(coefficient x operand, operand local to the node) that the per-node programs are made of."""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from mesocircuit.ccode.meta import PlantFacts, plant_facts
from mesocircuit.core.errors import GraphError, InputError
from mesocircuit.graph.execute import delay_free_schedule
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.graph.kinds import kind_is

__all__ = ["CodegenError", "Terms", "Wiring", "read_wiring", "Layout", "node_layout", "resolve_terms", "ranges_of",
           "BlockNames", "X", "W", "IN", "OUT", "SUM", "CELL", "NONE", "OPERAND_NAMES"]

# operand kinds of a term (the table-driven C code uses the same numbers)
X, W, IN, OUT, SUM, CELL, NONE = 0, 1, 2, 3, 4, 5, 6
OPERAND_NAMES = {X: "x_local", W: "w_local", IN: "inbox", OUT: "outbox", SUM: "s", CELL: "line"}


class CodegenError(GraphError):
    """The graph has a shape the C backend cannot turn into per-node code (says which block, why)."""


@dataclass(frozen=True, eq=False)
class Terms:
    """Flat (coef, kind, idx, depth) lists; idx is local to the owning node (a state position for X/W,
    an inbox/outbox slot, a summer of the node, a line of the node with `depth` = the cell read)."""

    coef: np.ndarray
    kind: np.ndarray
    idx: np.ndarray
    depth: np.ndarray

    @property
    def size(self) -> int:
        return int(self.coef.size)

    def take(self, sel) -> "Terms":
        return Terms(self.coef[sel], self.kind[sel], self.idx[sel], self.depth[sel])


def ranges_of(owner: np.ndarray, count: int) -> np.ndarray:
    """CSR offsets for items sorted by owner 0..count-1."""
    return np.r_[0, np.cumsum(np.bincount(owner, minlength=count))].astype(np.int64)


def check_same_node(graph, reader_node, root_node, what) -> None:
    bad = np.flatnonzero(reader_node != root_node)
    if bad.size:
        q = int(bad[0])
        raise CodegenError(f"{what[q]} at node {int(reader_node[q])} reads a signal of node {int(root_node[q])} "
                           f"without a link; in the generated code nodes share signals only through LINK blocks")


@dataclass(frozen=True, eq=False)
class Wiring:
    """What each block does, read from the block-kind table (graph/kinds.py) so a registered kind works
    too, plus the fold of single-input feedthrough blocks into coefficient x root (a plant port p is
    root -1 - p). 'sum' kinds are summers; 'scale' kinds of latency 0 fold; a link kind carries a message
    between nodes (storage "link"); unit delays (storage "cell", latency 1: what the memory pass counts)
    are cells."""

    graph: SignalGraph
    facts: PlantFacts
    latency: np.ndarray
    is_plant: np.ndarray
    is_sum: np.ndarray
    is_link: np.ndarray
    is_cell: np.ndarray
    foldable: np.ndarray
    node: np.ndarray
    src: np.ndarray
    dst: np.ndarray
    sport: np.ndarray
    dport: np.ndarray
    in_edge: np.ndarray       # per block: its single input edge (-1 for summers, the plant, sources)
    froot: np.ndarray
    fcoef: np.ndarray
    levels: list
    rank: np.ndarray          # position in the delay-free schedule
    level_of: np.ndarray

    @property
    def n_blocks(self) -> int:
        return int(self.node.size)

    def edge_fold(self, edges):
        """(root, coef) each edge reads, its sign applied when it enters a summer."""
        s_ = self.src[edges]
        plant_src = self.is_plant[s_]
        root = np.where(plant_src, -1 - self.sport[edges], np.where(self.foldable[s_], self.froot[s_], s_))
        coef = np.where(plant_src | ~self.foldable[s_], 1.0, self.fcoef[s_])
        into_sum = self.is_sum[self.dst[edges]]
        return root, coef * np.where(into_sum, self.graph.sign[edges].astype(float), 1.0)

    def owner_node_of(self, root):
        """Network node that owns a root: the block's node, or the node of a plant port's state."""
        n = self.facts.n_states
        port = np.maximum(-1 - root, 0) % max(n, 1)
        return np.where(root < 0, self.facts.state_node[port] if n else 0, self.node[np.maximum(root, 0)])


def read_wiring(graph: SignalGraph) -> Wiring:
    """Read the block kinds, refuse what the C backend cannot store, schedule, and fold feedthroughs."""
    facts = plant_facts(graph)
    if graph.plant_block is None:
        raise InputError("the graph has no plant block: the harness closes the loop through the plant's ports; "
                         "compile with compile_maps(..., plant_block=True)")
    latency = graph.latency().astype(np.int64)
    is_plant = kind_is(graph.kind, "evaluation", "plant")
    is_sum = kind_is(graph.kind, "evaluation", "sum")
    is_scale = kind_is(graph.kind, "evaluation", "scale")
    is_link = kind_is(graph.kind, "storage", "link")
    is_cell = kind_is(graph.kind, "storage", "cell") & (latency == 1)
    stored = is_scale & (latency >= 1) & ~is_link & ~is_cell
    if stored.any():
        b = int(np.flatnonzero(stored)[0])
        raise CodegenError(f"{graph.block_name(b)} (block {b}) stores {int(latency[b])} step(s) of memory in a kind "
                           f"the C backend does not store: it keeps memory as chains of unit delays (DELAY), the "
                           f"cells the memory pass counts; express that block with DELAY blocks and a gain")
    node = graph.node.astype(np.int64)
    nb = graph.n_blocks
    src, dst = graph.src.astype(np.int64), graph.dst.astype(np.int64)
    sport, dport = graph.src_port.astype(np.int64), graph.dst_port.astype(np.int64)
    if np.any((node < 0) & ~is_plant):
        b = int(np.flatnonzero((node < 0) & ~is_plant)[0])
        raise CodegenError(f"{graph.block_name(b)} (block {b}) belongs to no node; every controller block needs one")
    levels = delay_free_schedule(graph)           # also refuses algebraic loops, port by port
    rank = np.full(nb, nb, dtype=np.int64)
    if levels:
        order = np.concatenate(levels)
        rank[order] = np.arange(order.size)
    level_of = np.full(nb, -1, dtype=np.int64)
    for lv, blocks in enumerate(levels):
        level_of[blocks] = lv
    # fold gains / sensors / actuators into (root, coef), chasing chains of feedthroughs
    in_edge = np.full(nb, -1, dtype=np.int64)
    single = ~is_sum[dst] & ~is_plant[dst]
    in_edge[dst[single]] = np.flatnonzero(single)
    foldable = is_scale & (latency == 0) & ~is_link
    froot = np.arange(nb, dtype=np.int64)
    fcoef = np.ones(nb)
    fb = np.flatnonzero(foldable)
    e = in_edge[fb]
    s = src[e]
    froot[fb] = np.where(is_plant[s], -1 - sport[e], s)
    fcoef[fb] = graph.coefficient()[fb]
    for _ in range(64):
        r = froot[fb]
        chase = (r >= 0) & foldable[np.maximum(r, 0)]
        if not chase.any():
            break
        b, r = fb[chase], r[chase]
        froot[b], fcoef[b] = froot[r], fcoef[b] * fcoef[r]
    return Wiring(graph, facts, latency, is_plant, is_sum, is_link, is_cell, foldable, node, src, dst, sport, dport,
                   in_edge, froot, fcoef, levels, rank, level_of)


@dataclass(frozen=True, eq=False)
class Layout:
    """Where every operand lives at its node: state positions, delay lines, inbox slots."""

    x_idx: np.ndarray
    x_off: np.ndarray
    xpos: np.ndarray          # per state: its position in its node's x_local
    u_idx: np.ndarray
    u_off: np.ndarray
    heads: np.ndarray         # first unit delay of each line, in (node, block) order
    line_of: np.ndarray       # per block: its line (-1 if not a cell)
    depth_of: np.ndarray      # per block: its depth in its line
    line_node: np.ndarray
    line_len: np.ndarray
    line_off: np.ndarray
    line_cell: np.ndarray
    line_local: np.ndarray
    links: np.ndarray         # link blocks in (reader node, block) order: one inbox slot each
    in_off: np.ndarray
    in_pos: np.ndarray        # per block: its inbox slot at its node


def node_layout(w: Wiring) -> Layout:
    """Node I/O in index order; delay lines as maximal chains of unit delays (line l of node i holds its
    write value at depths 1..len); one inbox slot per incoming link."""
    facts, graph, node, nb, N = w.facts, w.graph, w.node, w.n_blocks, w.facts.n_nodes
    n = facts.n_states
    x_idx = np.argsort(facts.state_node, kind="stable")
    x_off = ranges_of(facts.state_node, N)
    xpos = np.empty(n, dtype=np.int64)
    xpos[x_idx] = np.arange(n) - x_off[facts.state_node[x_idx]]
    u_idx = np.argsort(facts.actuator_node, kind="stable")
    u_off = ranges_of(facts.actuator_node, N)

    delays = np.flatnonzero(w.is_cell)
    d_src = w.src[w.in_edge[delays]]
    chained = w.is_cell[d_src]
    succ = np.bincount(d_src[chained], minlength=nb)
    if np.any(succ > 1):
        b = int(np.flatnonzero(succ > 1)[0])
        raise CodegenError(f"{graph.block_name(b)} (block {b}) feeds {int(succ[b])} unit delays; a delay line must "
                           f"be a chain (tap one line at several lags instead of branching it)")
    check_same_node(graph, node[delays[chained]], node[d_src[chained]], BlockNames(graph, delays[chained]))
    next_of = np.full(nb, -1, dtype=np.int64)
    next_of[d_src[chained]] = delays[chained]
    heads = delays[~chained]
    heads = heads[np.lexsort((heads, node[heads]))]
    line_of = np.full(nb, -1, dtype=np.int64)
    depth_of = np.zeros(nb, dtype=np.int64)
    cur, depth = heads.copy(), 1
    line_ids = np.arange(heads.size)
    while cur.size:
        line_of[cur], depth_of[cur] = line_ids, depth
        nxt = next_of[cur]
        keep = nxt >= 0
        cur, line_ids, depth = nxt[keep], line_ids[keep], depth + 1
    if np.any(line_of[delays] < 0):
        b = int(delays[line_of[delays] < 0][0])
        raise CodegenError(f"{graph.block_name(b)} (block {b}) sits on a ring of unit delays that nothing feeds")
    line_node = node[heads]
    line_len = np.zeros(heads.size, dtype=np.int64)
    np.maximum.at(line_len, line_of[delays], depth_of[delays])
    line_off = ranges_of(line_node, N)
    line_cell = np.r_[0, np.cumsum(line_len)[:-1]].astype(np.int64)
    line_local = np.arange(heads.size) - line_off[line_node]

    links = np.flatnonzero(w.is_link)
    links = links[np.lexsort((links, node[links]))]
    in_off = ranges_of(node[links], N)
    in_pos = np.full(nb, -1, dtype=np.int64)
    in_pos[links] = np.arange(links.size) - in_off[node[links]]
    return Layout(x_idx, x_off, xpos, u_idx, u_off, heads, line_of, depth_of, line_node, line_len, line_off,
                   line_cell, line_local, links, in_off, in_pos)


def resolve_terms(w: Wiring, lay: Layout, root, coef, at, what) -> Terms:
    """(root, coef) read at node `at` -> Terms with kind/idx local to that node (a summer's idx stays its
    block id until the summers are ordered)."""
    check_same_node(w.graph, at, w.owner_node_of(root), what)
    n = w.facts.n_states
    k_ = np.full(root.size, NONE, dtype=np.int64)
    idx = np.zeros(root.size, dtype=np.int64)
    dep = np.zeros(root.size, dtype=np.int64)
    port = -1 - root
    xs = (root < 0) & (port < n)
    ws = (root < 0) & (port >= n)
    k_[xs], idx[xs] = X, lay.xpos[port[xs]]
    k_[ws], idx[ws] = W, lay.xpos[port[ws] - n]
    r = np.maximum(root, 0)
    for mask, kk in ((w.is_sum[r], SUM), (w.is_cell[r], CELL), (w.is_link[r], IN)):
        mask &= root >= 0
        k_[mask] = kk
    sm = k_ == SUM
    idx[sm] = root[sm]
    cm = k_ == CELL
    idx[cm], dep[cm] = lay.line_local[lay.line_of[root[cm]]], lay.depth_of[root[cm]]
    im = k_ == IN
    idx[im] = lay.in_pos[root[im]]
    return Terms(coef.astype(float), k_, idx, dep)


class BlockNames:
    """Lazy block names for error messages (building 10^6 strings up front would cost seconds)."""

    def __init__(self, graph, blocks):
        self.graph, self.blocks = graph, blocks

    def __getitem__(self, q):
        b = int(self.blocks[q])
        return f"{self.graph.block_name(b)} (block {b})"
