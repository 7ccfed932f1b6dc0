"""Per-node programs lowered from the graph IR: what each network node computes in one step, as flat
arrays shared by both C emitters (one step function per node, or one generic step over tables).

Read from the wiring like the vectorized executor reads it: single-input feedthrough blocks (gains,
sensors, actuators) fold into a coefficient times a *root* (a summer, a unit-delay cell, an incoming
link, or a plant port), so a node's program is a list of summers, each a sum of coefficient x operand
terms, plus its actuator commands, its outgoing messages and the writes into its delay lines.

A step runs in two phases because a latency-0 link delivers a signal in the step it is formed:
  send  the signals the node's outgoing links carry (and what they need), from x, w, stored cells and
        the messages of latency >= 1 that the network has already delivered;
  step  with every message due now in the inbox: the remaining summers, the actuator commands, and
        the delay-line update (each line is a ring buffer with its own 16-bit write position).
Phase-1 values that phase 2 reuses are handed over in the node's outbox (sent or kept locally).
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from mesocircuit.codegen.meta import PlantFacts, plant_facts
from mesocircuit.errors import GraphError, InputError
from mesocircuit.graph.execute import delay_free_schedule
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.graph.kinds import kind_is

__all__ = ["NodePrograms", "build_programs", "X", "W", "IN", "OUT", "SUM", "CELL", "NONE", "OPERAND_NAMES"]

# operand kinds of a term (the table-driven C code uses the same numbers)
X, W, IN, OUT, SUM, CELL, NONE = 0, 1, 2, 3, 4, 5, 6
OPERAND_NAMES = {X: "x_local", W: "w_local", IN: "inbox", OUT: "outbox", SUM: "s", CELL: "line"}
LINE_LIMIT = 65535   # cells per delay line: its head is a 16-bit index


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


@dataclass(frozen=True, eq=False)
class NodePrograms:
    """All nodes' programs. Per node i, ranges into flat arrays: states x_idx[x_off[i]:x_off[i+1]]
    (x_local and w_local order), actuators u_idx[u_off[i]:...] (u_local order, each with one term in
    `act`, kind NONE when no block drives it), lines [line_off[i], line_off[i+1]) (length line_len,
    first cell line_cell, fed by the term `write`), summers [sum_off[i], sum_off[i+1]) (the first
    n_send[i] in phase 1; summer s sums terms[term_off[s]:term_off[s+1]]), outbox slots
    [out_off[i], ...) (term `out`; `out_links` = links that carry it, 0 for a slot kept for phase 2),
    inbox slots [in_off[i], ...) (one per incoming link: IR block in_link, latency in_latency, fed by
    global outbox slot in_from). Within a summer the terms reading delay cells come last, from
    `term_cells[s]` on (the table-driven loop reads them without a branch per term)."""

    facts: PlantFacts
    x_off: np.ndarray
    x_idx: np.ndarray
    u_off: np.ndarray
    u_idx: np.ndarray
    act: Terms
    line_off: np.ndarray
    line_len: np.ndarray
    line_cell: np.ndarray
    line_source: np.ndarray
    write: Terms
    sum_off: np.ndarray
    n_send: np.ndarray
    sum_block: np.ndarray
    term_off: np.ndarray
    terms: Terms
    out_off: np.ndarray
    out: Terms
    out_links: np.ndarray
    out_block: np.ndarray
    in_off: np.ndarray
    in_link: np.ndarray
    in_latency: np.ndarray
    in_from: np.ndarray
    in_source_node: np.ndarray
    term_cells: np.ndarray
    gain_blocks: np.ndarray    # per node: GAIN blocks of the IR at the node (the multiplies it owns)
    # per inbox slot: a latency-0 link of the IR that sends a stored cell, generated as a latency-1 link
    # sending the cell before it (one link element more than the memory pass counts); None: none
    in_retimed: np.ndarray | None = None
    # per inbox slot: the steps of a sensing delay the link reads through, added to its latency (elements the
    # memory pass counts once, at the sensing node); None: no link reads one
    in_composed: np.ndarray | None = None

    @property
    def n_nodes(self) -> int:
        return int(self.x_off.size - 1)

    @property
    def n_cells(self) -> int:
        return int(self.line_len.sum())

    def cells_of(self, i: int) -> int:
        a, b = self.line_off[i], self.line_off[i + 1]
        return int(self.line_len[a:b].sum())


def _ranges_of(owner: np.ndarray, count: int) -> np.ndarray:
    """CSR offsets for items sorted by owner 0..count-1."""
    return np.r_[0, np.cumsum(np.bincount(owner, minlength=count))].astype(np.int64)


def _cross(graph, reader_node, root_node, what) -> None:
    bad = np.flatnonzero(reader_node != root_node)
    if bad.size:
        q = int(bad[0])
        raise CodegenError(f"{what[q]} at node {int(reader_node[q])} reads a signal of node {int(root_node[q])} "
                           f"without a link; in the generated code nodes share signals only through LINK blocks")


def build_programs(graph: SignalGraph) -> NodePrograms:
    """Lower a compiled graph (with its plant block) to per-node programs; vectorized throughout."""
    facts = plant_facts(graph)
    n, N = facts.n_states, facts.n_nodes
    plant = graph.plant_block
    if plant is None:
        raise InputError("the graph has no plant block: the harness closes the loop through the plant's ports; "
                         "compile with compile_maps(..., plant_block=True)")
    # what each block does, from the block-kind table (graph/kinds.py), so a registered kind works too:
    # 'sum' kinds are summers; 'scale' kinds of latency 0 fold into coefficient x root; a link kind
    # carries a message between nodes (storage "link"); unit delays (storage "cell", latency 1: what the
    # memory pass counts) are cells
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
    name = graph.block_name
    levels = delay_free_schedule(graph)           # also refuses algebraic loops, port by port
    rank = np.full(nb, nb, dtype=np.int64)
    if levels:
        order = np.concatenate(levels)
        rank[order] = np.arange(order.size)
    level_of = np.full(nb, -1, dtype=np.int64)
    for lv, blocks in enumerate(levels):
        level_of[blocks] = lv

    # ---- fold gains / sensors / actuators into (root, coef); a plant port p is root -1 - p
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

    def edge_fold(edges):
        s_ = src[edges]
        plant_src = is_plant[s_]
        root = np.where(plant_src, -1 - sport[edges], np.where(foldable[s_], froot[s_], s_))
        coef = np.where(plant_src | ~foldable[s_], 1.0, fcoef[s_])
        into_sum = is_sum[dst[edges]]
        return root, coef * np.where(into_sum, graph.sign[edges].astype(float), 1.0)

    def owner_node_of(root):
        """Network node that owns a root: the block's node, or the node of a plant port's state."""
        port = np.maximum(-1 - root, 0) % max(n, 1)
        return np.where(root < 0, facts.state_node[port] if n else 0, node[np.maximum(root, 0)])

    # ---- node I/O: states (x_local, w_local) and actuators (u_local) of each node, in index order
    x_idx = np.argsort(facts.state_node, kind="stable")
    x_off = _ranges_of(facts.state_node, N)
    xpos = np.empty(n, dtype=np.int64)
    xpos[x_idx] = np.arange(n) - x_off[facts.state_node[x_idx]]
    u_idx = np.argsort(facts.actuator_node, kind="stable")
    u_off = _ranges_of(facts.actuator_node, N)

    # ---- delay lines: maximal chains of unit delays; line l of node i holds its write value at depths 1..len
    delays = np.flatnonzero(is_cell)
    d_src = src[in_edge[delays]]
    chained = is_cell[d_src]
    succ = np.bincount(d_src[chained], minlength=nb)
    if np.any(succ > 1):
        b = int(np.flatnonzero(succ > 1)[0])
        raise CodegenError(f"{name(b)} (block {b}) feeds {int(succ[b])} unit delays; a delay line must be a chain "
                           f"(tap one line at several lags instead of branching it)")
    _cross(graph, node[delays[chained]], node[d_src[chained]], _Names(graph, delays[chained]))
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
        raise CodegenError(f"{name(b)} (block {b}) sits on a ring of unit delays that nothing feeds")
    line_node = node[heads]
    line_len = np.zeros(heads.size, dtype=np.int64)
    np.maximum.at(line_len, line_of[delays], depth_of[delays])
    line_off = _ranges_of(line_node, N)
    line_cell = np.r_[0, np.cumsum(line_len)[:-1]].astype(np.int64)
    line_local = np.arange(heads.size) - line_off[line_node]

    # ---- inbox: one slot per incoming link, in (reader node, block) order
    links = np.flatnonzero(is_link)
    links = links[np.lexsort((links, node[links]))]
    in_off = _ranges_of(node[links], N)
    in_pos = np.full(nb, -1, dtype=np.int64)
    in_pos[links] = np.arange(links.size) - in_off[node[links]]

    summers = np.flatnonzero(is_sum)

    def resolve(root, coef, at, what):
        """(root, coef) read at node `at` -> Terms with kind/idx local to that node."""
        _cross(graph, at, owner_node_of(root), what)
        k_ = np.full(root.size, NONE, dtype=np.int64)
        idx = np.zeros(root.size, dtype=np.int64)
        dep = np.zeros(root.size, dtype=np.int64)
        port = -1 - root
        xs = (root < 0) & (port < n)
        ws = (root < 0) & (port >= n)
        k_[xs], idx[xs] = X, xpos[port[xs]]
        k_[ws], idx[ws] = W, xpos[port[ws] - n]
        r = np.maximum(root, 0)
        for mask, kk in ((is_sum[r], SUM), (is_cell[r], CELL), (is_link[r], IN)):
            mask &= root >= 0
            k_[mask] = kk
        sm = k_ == SUM
        idx[sm] = root[sm]                        # block id for now; made node-local below
        cm = k_ == CELL
        idx[cm], dep[cm] = line_local[line_of[root[cm]]], depth_of[root[cm]]
        im = k_ == IN
        idx[im] = in_pos[root[im]]
        return Terms(coef.astype(float), k_, idx, dep)

    # ---- summer terms in (summer, input port) order
    se = np.flatnonzero(is_sum[dst])
    se = se[np.lexsort((dport[se], dst[se]))]
    root, coef = edge_fold(se)
    sum_terms = resolve(root, coef, node[dst[se]], _Names(graph, dst[se]))
    owner = dst[se]
    # ---- actuator commands, line writes and link sources
    pe = np.flatnonzero(is_plant[dst])
    p_port = dport[pe]
    root, coef = edge_fold(pe)
    act_terms = resolve(root, coef, facts.actuator_node[p_port], _Names(graph, src[pe]))
    root, coef = edge_fold(in_edge[heads])
    write = resolve(root, coef, line_node, _Names(graph, heads))
    le = in_edge[links]
    s_ = src[le]
    # a link reading a sensing delay (a storage-"link" kind that joins no nodes, e.g. M-Design's w_j(t - s)
    # sent on to a neighbour) is generated as one link from the sensor, its latency the two added: the
    # sending node forms the signal itself, and the reader's buffer holds the s steps it waits too
    latency = latency.copy()
    joins = kind_is(graph.kind, "joins_nodes", True)
    composed = np.zeros(links.size, dtype=np.int64)
    for _ in range(nb):
        via = is_link[s_] & ~joins[s_] & joins[links]
        if not via.any():
            break
        composed[via] += latency[s_[via]]
        le = le.copy()
        le[via] = in_edge[s_[via]]
        s_ = src[le]
    latency[links] += composed
    sender = np.where(is_plant[s_], facts.state_node[np.minimum(sport[le], 2 * n - 1) % max(n, 1)],
                      node[s_])
    root, coef = edge_fold(le)
    sent = resolve(root, coef, sender, _Names(graph, links))
    # a latency-0 link sending a stored cell (broadcast: delta-hat_j(t - d) from j's history) carries what
    # a latency-1 link sending the cell before it carries (depth d - 1; for d = 1 the line's input): so
    # generated, the message is in the inbox before the send phase, and a fresh signal that depends on it
    # (delta-hat through x-hat) still goes out in the same step's single round of messages
    retimed = (sent.kind == CELL) & (latency[links] == 0)
    if retimed.any():
        latency[links[retimed]] = 1
        coef_, kind_, idx_, dep_ = sent.coef.copy(), sent.kind.copy(), sent.idx.copy(), sent.depth.copy()
        q = np.flatnonzero(retimed)
        deeper = q[sent.depth[q] > 1]
        dep_[deeper] -= 1
        top = q[sent.depth[q] == 1]
        line = line_of[root[top]]
        coef_[top] *= write.coef[line]
        kind_[top], idx_[top], dep_[top] = write.kind[line], write.idx[line], write.depth[line]
        sent = Terms(coef_, kind_, idx_, dep_)
    relay = sent.kind == IN
    if relay.any():
        q = int(np.flatnonzero(relay)[0])
        raise CodegenError(f"{name(int(links[q]))} forwards a message that node {int(sender[q])} itself received "
                           f"over a link; the generated code sends only signals a node forms itself")

    # ---- phases: a summer is 'late' when it depends, within the step, on a latency-0 message
    late = np.zeros(nb, dtype=bool)
    now = (sum_terms.kind == IN)
    now[now] = latency[links[in_off[node[owner[now]]] + sum_terms.idx[now]]] == 0
    late[owner[now]] = True
    sum_ref = sum_terms.kind == SUM
    ref_owner, ref_target = owner[sum_ref], sum_terms.idx[sum_ref]
    ref_level = level_of[ref_owner]
    for lv in range(len(levels)):
        sel = ref_level == lv
        if sel.any():
            np.logical_or.at(late, ref_owner[sel], late[ref_target[sel]])
    bad = (sent.kind == SUM) & late[np.where(sent.kind == SUM, sent.idx, 0)]
    if bad.any():
        q = int(np.flatnonzero(bad)[0])
        raise CodegenError(f"{name(int(links[q]))} sends {name(int(sent.idx[q]))}, which already depends on a "
                           f"latency-0 message of the same step (a relay); give that link a latency of 1 or more")
    early = np.zeros(nb, dtype=bool)
    early[sent.idx[sent.kind == SUM]] = True
    for lv in range(len(levels) - 1, -1, -1):
        sel = (ref_level == lv) & early[ref_owner]
        early[ref_target[sel]] = True
    # summers of a node: phase 1 (early) first, each phase in schedule order
    summers = summers[np.lexsort((rank[summers], ~early[summers], node[summers]))]
    sum_off = _ranges_of(node[summers], N)
    sum_local = np.full(nb, -1, dtype=np.int64)
    sum_local[summers] = np.arange(summers.size) - sum_off[node[summers]]
    n_send = np.bincount(node[summers[early[summers]]], minlength=N).astype(np.int64)
    pos_of_summer = np.full(nb, -1, dtype=np.int64)
    pos_of_summer[summers] = np.arange(summers.size)
    is_cell = sum_terms.kind == CELL
    term_order = np.lexsort((is_cell, pos_of_summer[owner]))      # stable: port order within each group
    sum_terms, owner, is_cell = sum_terms.take(term_order), owner[term_order], is_cell[term_order]
    term_off = np.r_[0, np.cumsum(np.bincount(pos_of_summer[owner], minlength=summers.size))].astype(np.int64)
    term_cells = term_off[1:] - np.bincount(pos_of_summer[owner[is_cell]], minlength=summers.size)

    # ---- outbox: the signals links carry, plus phase-1 summers that phase 2 reuses
    phase2_owner = ~early[owner]
    reuse = [(node[owner[phase2_owner]], sum_terms.idx[phase2_owner], sum_terms.kind[phase2_owner]),
             (facts.actuator_node[p_port], act_terms.idx, act_terms.kind), (line_node, write.idx, write.kind)]
    keep_node, keep_blk = [], []
    for at, idx, kk in reuse:
        m_ = (kk == SUM) & early[np.where(kk == SUM, idx, 0)]
        keep_node.append(at[m_])
        keep_blk.append(idx[m_])
    keep_node, keep_blk = np.concatenate(keep_node), np.concatenate(keep_blk)
    cand_node = np.r_[sender, keep_node]
    cand = Terms(np.r_[sent.coef, np.ones(keep_blk.size)], np.r_[sent.kind, np.full(keep_blk.size, SUM)],
                 np.r_[sent.idx, keep_blk], np.r_[sent.depth, np.zeros(keep_blk.size, dtype=np.int64)])
    keys = np.column_stack([cand_node, cand.kind, cand.idx, cand.depth, cand.coef.view(np.int64)])
    uniq, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inv = inv.ravel()
    out = cand.take(first)
    out_node = uniq[:, 0]
    out_off = _ranges_of(out_node, N)
    out_links = np.bincount(inv[:links.size], minlength=uniq.shape[0]).astype(np.int64)
    in_from = inv[:links.size]
    out_block = np.where(out.kind == SUM, out.idx, -1)
    slot_of_summer = np.full(nb, -1, dtype=np.int64)
    plain = (out.kind == SUM) & (out.coef == 1.0)
    slot_of_summer[out.idx[plain]] = np.flatnonzero(plain) - out_off[out_node[plain]]

    def localize(t: Terms, to_out: np.ndarray) -> Terms:
        kk, idx = t.kind.copy(), t.idx.copy()
        sm = kk == SUM
        go = sm & to_out
        kk[go], idx[go] = OUT, slot_of_summer[idx[go]]
        stay = sm & ~to_out
        idx[stay] = sum_local[idx[stay]]
        return Terms(t.coef, kk, idx, t.depth)

    def early_ref(t):
        return (t.kind == SUM) & early[np.where(t.kind == SUM, t.idx, 0)]

    sum_terms = localize(sum_terms, early_ref(sum_terms) & ~early[owner])
    out = localize(out, np.zeros(out.size, dtype=bool))
    write = localize(write, early_ref(write))
    act_full = localize(act_terms, early_ref(act_terms))
    act = Terms(np.zeros(facts.n_inputs), np.full(facts.n_inputs, NONE, dtype=np.int64),
                np.zeros(facts.n_inputs, dtype=np.int64), np.zeros(facts.n_inputs, dtype=np.int64))
    act.coef[p_port], act.kind[p_port], act.idx[p_port], act.depth[p_port] = (act_full.coef, act_full.kind,
                                                                              act_full.idx, act_full.depth)
    act = act.take(u_idx)

    if line_len.size and int(line_len.max()) > LINE_LIMIT:
        q = int(np.argmax(line_len))
        raise CodegenError(f"a delay line of node {int(line_node[q])} has {int(line_len[q])} cells; the generated "
                           f"ring buffers index at most {LINE_LIMIT} (shorten the horizon)")
    gains = np.flatnonzero(kind_is(graph.kind, "value", "gain"))
    return NodePrograms(
        facts=facts, x_off=x_off, x_idx=x_idx, u_off=u_off, u_idx=u_idx, act=act,
        line_off=line_off, line_len=line_len, line_cell=line_cell,
        line_source=graph.source[heads].astype(np.int64), write=write,
        sum_off=sum_off, n_send=n_send, sum_block=summers, term_off=term_off, terms=sum_terms,
        out_off=out_off, out=out, out_links=out_links, out_block=out_block,
        in_off=in_off, in_link=links, in_latency=latency[links], in_from=in_from,
        in_source_node=sender, term_cells=term_cells.astype(np.int64), gain_blocks=np.bincount(node[gains], minlength=N),
        in_retimed=retimed if retimed.any() else None, in_composed=composed if composed.any() else None)


class _Names:
    """Lazy block names for error messages (building 10^6 strings up front would cost seconds)."""

    def __init__(self, graph, blocks):
        self.graph, self.blocks = graph, blocks

    def __getitem__(self, q):
        b = int(self.blocks[q])
        return f"{self.graph.block_name(b)} (block {b})"
