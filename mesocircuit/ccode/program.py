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
Phase-1 values that phase 2 reuses are handed over in the node's outbox (sent or kept locally). A latency-0
link of a stored cell is generated one step earlier from the cell's input where that input is formed in the
send phase (one round of messages even when a sent signal depends on it), else it sends the cell itself
(the IOP's u_p'(t-1): u_p'(t) waits for this step's y messages).
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from mesocircuit.ccode.meta import PlantFacts
from mesocircuit.ccode.wiring import (CELL, IN, NONE, OPERAND_NAMES, OUT, SUM, W, X, BlockNames, CodegenError,
                                        Layout, Terms, Wiring, node_layout, ranges_of, read_wiring, resolve_terms)
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.graph.kinds import kind_is

__all__ = ["NodePrograms", "build_programs", "CodegenError", "Terms", "X", "W", "IN", "OUT", "SUM", "CELL", "NONE",
           "OPERAND_NAMES"]

LINE_LIMIT = 65535   # cells per delay line: its head is a 16-bit index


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


@dataclass(frozen=True, eq=False)
class _Sent:
    """What each link carries, read at its sending node."""

    terms: Terms
    sender: np.ndarray        # per link: the node that forms its signal
    latency: np.ndarray       # per block, with sensing delays composed into the links that read them
    composed: np.ndarray      # per link: the sensing-delay steps added to its latency
    retimed: np.ndarray       # per link: a latency-0 link of a stored cell, generated as latency 1
    as_cell: Terms            # per link: the stored cell it sends at latency 0 (before any retiming)


def _link_sources(w: Wiring, lay: Layout, write: Terms) -> _Sent:
    """The signal each link sends. A link reading a sensing delay (a storage-"link" kind that joins no
    nodes, e.g. M-Design's w_j(t - s) sent on to a neighbour) is generated as one link from the sensor,
    its latency the two added: the sending node forms the signal itself, and the reader's buffer holds
    the s steps it waits too."""
    graph, facts, links = w.graph, w.facts, lay.links
    n = facts.n_states
    le = w.in_edge[links]
    s_ = w.src[le]
    latency = w.latency.copy()
    joins = kind_is(graph.kind, "joins_nodes", True)
    composed = np.zeros(links.size, dtype=np.int64)
    for _ in range(w.n_blocks):
        via = w.is_link[s_] & ~joins[s_] & joins[links]
        if not via.any():
            break
        composed[via] += latency[s_[via]]
        le = le.copy()
        le[via] = w.in_edge[s_[via]]
        s_ = w.src[le]
    latency[links] += composed
    sender = np.where(w.is_plant[s_], facts.state_node[np.minimum(w.sport[le], 2 * n - 1) % max(n, 1)],
                      w.node[s_])
    root, coef = w.edge_fold(le)
    sent = resolve_terms(w, lay, root, coef, sender, BlockNames(graph, links))
    # a latency-0 link sending a stored cell (broadcast: delta-hat_j(t - d) from j's history) carries what
    # a latency-1 link sending the cell before it carries (depth d - 1; for d = 1 the line's input): so
    # generated, the message is in the inbox before the send phase, and a fresh signal that depends on it
    # (delta-hat through x-hat) still goes out in the same step's single round of messages
    retimed = (sent.kind == CELL) & (latency[links] == 0)
    as_cell = sent
    if retimed.any():
        latency[links[retimed]] = 1
        coef_, kind_, idx_, dep_ = sent.coef.copy(), sent.kind.copy(), sent.idx.copy(), sent.depth.copy()
        q = np.flatnonzero(retimed)
        deeper = q[sent.depth[q] > 1]
        dep_[deeper] -= 1
        top = q[sent.depth[q] == 1]
        line = lay.line_of[root[top]]
        coef_[top] *= write.coef[line]
        kind_[top], idx_[top], dep_[top] = write.kind[line], write.idx[line], write.depth[line]
        sent = Terms(coef_, kind_, idx_, dep_)
    relay = sent.kind == IN
    if relay.any():
        q = int(np.flatnonzero(relay)[0])
        raise CodegenError(f"{graph.block_name(int(links[q]))} forwards a message that node {int(sender[q])} itself "
                           f"received over a link; the generated code sends only signals a node forms itself")
    return _Sent(sent, sender, latency, composed, retimed, as_cell)


def _late_summers(w: Wiring, lay: Layout, sum_terms: Terms, owner: np.ndarray, sent: _Sent) -> np.ndarray:
    """Per block: True for the summers that depend, within the step, on a latency-0 message."""
    late = np.zeros(w.n_blocks, dtype=bool)
    now = (sum_terms.kind == IN)
    now[now] = sent.latency[lay.links[lay.in_off[w.node[owner[now]]] + sum_terms.idx[now]]] == 0
    late[owner[now]] = True
    sum_ref = sum_terms.kind == SUM
    ref_owner, ref_target = owner[sum_ref], sum_terms.idx[sum_ref]
    ref_level = w.level_of[ref_owner]
    for lv in range(len(w.levels)):
        sel = ref_level == lv
        if sel.any():
            np.logical_or.at(late, ref_owner[sel], late[ref_target[sel]])
    return late


def _send_cells_when_late(w: Wiring, lay: Layout, sum_terms: Terms, owner: np.ndarray, sent: _Sent) -> _Sent:
    """Retiming undone where it cannot be done: a latency-0 link of a stored cell whose line's input is formed late
    in the step (the IOP's u_p'(t-1), whose u_p'(t) waits for this step's y messages) sends the cell itself in the
    send phase, at latency 0, the value the cell holds before the step; repeated while undoing one makes another
    link's input late. Nothing changes where every retimed link's input is formed in the send phase."""
    links = lay.links
    for _ in range(links.size + 1):
        late = _late_summers(w, lay, sum_terms, owner, sent)
        t = sent.terms
        undo = sent.retimed & (t.kind == SUM) & late[np.where(t.kind == SUM, t.idx, 0)]
        if not undo.any():
            return sent
        latency, retimed = sent.latency.copy(), sent.retimed.copy()
        latency[links[undo]] -= 1
        retimed[undo] = False
        keep = np.where(undo, np.arange(links.size) + links.size, np.arange(links.size))
        both = Terms(*(np.r_[getattr(t, f), getattr(sent.as_cell, f)] for f in ("coef", "kind", "idx", "depth")))
        sent = _Sent(both.take(keep), sent.sender, latency, sent.composed, retimed, sent.as_cell)
    return sent


def _early_summers(w: Wiring, lay: Layout, sum_terms: Terms, owner: np.ndarray, sent: _Sent) -> np.ndarray:
    """Per block: True for the summers of the send phase (what outgoing links need). A summer is 'late'
    when it depends, within the step, on a latency-0 message; a link may not send a late one."""
    nb, links = w.n_blocks, lay.links
    late = _late_summers(w, lay, sum_terms, owner, sent)
    sum_ref = sum_terms.kind == SUM
    ref_owner, ref_target = owner[sum_ref], sum_terms.idx[sum_ref]
    ref_level = w.level_of[ref_owner]
    out = sent.terms
    bad = (out.kind == SUM) & late[np.where(out.kind == SUM, out.idx, 0)]
    if bad.any():
        q = int(np.flatnonzero(bad)[0])
        raise CodegenError(f"{w.graph.block_name(int(links[q]))} sends {w.graph.block_name(int(out.idx[q]))}, which "
                           f"already depends on a latency-0 message of the same step (a relay); give that link a "
                           f"latency of 1 or more")
    early = np.zeros(nb, dtype=bool)
    early[out.idx[out.kind == SUM]] = True
    for lv in range(len(w.levels) - 1, -1, -1):
        sel = (ref_level == lv) & early[ref_owner]
        early[ref_target[sel]] = True
    return early


@dataclass(frozen=True, eq=False)
class _Outbox:
    out: Terms
    out_node: np.ndarray
    out_off: np.ndarray
    out_links: np.ndarray
    in_from: np.ndarray
    out_block: np.ndarray
    slot_of_summer: np.ndarray


def _outbox(w: Wiring, sent: _Sent, early: np.ndarray, reuse) -> _Outbox:
    """The signals links carry plus the phase-1 summers that phase 2 reuses (`reuse`: (node, idx, kind)
    triples of the terms read in phase 2), one slot per distinct (node, operand, coefficient)."""
    keep_node, keep_blk = [], []
    for at, idx, kk in reuse:
        m_ = (kk == SUM) & early[np.where(kk == SUM, idx, 0)]
        keep_node.append(at[m_])
        keep_blk.append(idx[m_])
    keep_node, keep_blk = np.concatenate(keep_node), np.concatenate(keep_blk)
    t, n_links = sent.terms, sent.sender.size
    cand_node = np.r_[sent.sender, keep_node]
    cand = Terms(np.r_[t.coef, np.ones(keep_blk.size)], np.r_[t.kind, np.full(keep_blk.size, SUM)],
                 np.r_[t.idx, keep_blk], np.r_[t.depth, np.zeros(keep_blk.size, dtype=np.int64)])
    keys = np.column_stack([cand_node, cand.kind, cand.idx, cand.depth, cand.coef.view(np.int64)])
    uniq, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inv = inv.ravel()
    out = cand.take(first)
    out_node = uniq[:, 0]
    out_off = ranges_of(out_node, w.facts.n_nodes)
    out_links = np.bincount(inv[:n_links], minlength=uniq.shape[0]).astype(np.int64)
    out_block = np.where(out.kind == SUM, out.idx, -1)
    slot_of_summer = np.full(w.n_blocks, -1, dtype=np.int64)
    plain = (out.kind == SUM) & (out.coef == 1.0)
    slot_of_summer[out.idx[plain]] = np.flatnonzero(plain) - out_off[out_node[plain]]
    return _Outbox(out, out_node, out_off, out_links, inv[:n_links], out_block, slot_of_summer)


def _localize(t: Terms, to_out: np.ndarray, slot_of_summer: np.ndarray, sum_local: np.ndarray) -> Terms:
    """Summer operands made node-local: an outbox slot where `to_out`, else the summer's local index."""
    kk, idx = t.kind.copy(), t.idx.copy()
    sm = kk == SUM
    go = sm & to_out
    kk[go], idx[go] = OUT, slot_of_summer[idx[go]]
    stay = sm & ~to_out
    idx[stay] = sum_local[idx[stay]]
    return Terms(t.coef, kk, idx, t.depth)


def build_programs(graph: SignalGraph) -> NodePrograms:
    """Lower a compiled graph (with its plant block) to per-node programs; vectorized throughout."""
    w = read_wiring(graph)
    lay = node_layout(w)
    facts, node, N = w.facts, w.node, w.facts.n_nodes
    # summer terms in (summer, input port) order; actuator commands, line writes and link sources
    se = np.flatnonzero(w.is_sum[w.dst])
    se = se[np.lexsort((w.dport[se], w.dst[se]))]
    owner = w.dst[se]
    sum_terms = resolve_terms(w, lay, *w.edge_fold(se), node[owner], BlockNames(graph, owner))
    pe = np.flatnonzero(w.is_plant[w.dst])
    p_port = w.dport[pe]
    act_terms = resolve_terms(w, lay, *w.edge_fold(pe), facts.actuator_node[p_port], BlockNames(graph, w.src[pe]))
    write = resolve_terms(w, lay, *w.edge_fold(w.in_edge[lay.heads]), lay.line_node, BlockNames(graph, lay.heads))
    sent = _send_cells_when_late(w, lay, sum_terms, owner, _link_sources(w, lay, write))
    early = _early_summers(w, lay, sum_terms, owner, sent)

    # summers of a node: phase 1 (early) first, each phase in schedule order; cell terms last in each
    summers = np.flatnonzero(w.is_sum)
    summers = summers[np.lexsort((w.rank[summers], ~early[summers], node[summers]))]
    sum_off = ranges_of(node[summers], N)
    sum_local = np.full(w.n_blocks, -1, dtype=np.int64)
    sum_local[summers] = np.arange(summers.size) - sum_off[node[summers]]
    n_send = np.bincount(node[summers[early[summers]]], minlength=N).astype(np.int64)
    pos_of_summer = np.full(w.n_blocks, -1, dtype=np.int64)
    pos_of_summer[summers] = np.arange(summers.size)
    reads_cell = sum_terms.kind == CELL
    term_order = np.lexsort((reads_cell, pos_of_summer[owner]))      # stable: port order within each group
    sum_terms, owner, reads_cell = sum_terms.take(term_order), owner[term_order], reads_cell[term_order]
    term_off = np.r_[0, np.cumsum(np.bincount(pos_of_summer[owner], minlength=summers.size))].astype(np.int64)
    term_cells = term_off[1:] - np.bincount(pos_of_summer[owner[reads_cell]], minlength=summers.size)

    phase2_owner = ~early[owner]
    box = _outbox(w, sent, early, [(node[owner[phase2_owner]], sum_terms.idx[phase2_owner],
                                    sum_terms.kind[phase2_owner]),
                                   (facts.actuator_node[p_port], act_terms.idx, act_terms.kind),
                                   (lay.line_node, write.idx, write.kind)])

    def early_ref(t):
        return (t.kind == SUM) & early[np.where(t.kind == SUM, t.idx, 0)]

    slots = box.slot_of_summer
    sum_terms = _localize(sum_terms, early_ref(sum_terms) & ~early[owner], slots, sum_local)
    out = _localize(box.out, np.zeros(box.out.size, dtype=bool), slots, sum_local)
    write = _localize(write, early_ref(write), slots, sum_local)
    act_full = _localize(act_terms, early_ref(act_terms), slots, sum_local)
    act = Terms(np.zeros(facts.n_inputs), np.full(facts.n_inputs, NONE, dtype=np.int64),
                np.zeros(facts.n_inputs, dtype=np.int64), np.zeros(facts.n_inputs, dtype=np.int64))
    act.coef[p_port], act.kind[p_port], act.idx[p_port], act.depth[p_port] = (act_full.coef, act_full.kind,
                                                                              act_full.idx, act_full.depth)
    act = act.take(lay.u_idx)

    if lay.line_len.size and int(lay.line_len.max()) > LINE_LIMIT:
        q = int(np.argmax(lay.line_len))
        raise CodegenError(f"a delay line of node {int(lay.line_node[q])} has {int(lay.line_len[q])} cells; the "
                           f"generated ring buffers index at most {LINE_LIMIT} (shorten the horizon)")
    gains = np.flatnonzero(kind_is(graph.kind, "value", "gain"))
    links = lay.links
    return NodePrograms(
        facts=facts, x_off=lay.x_off, x_idx=lay.x_idx, u_off=lay.u_off, u_idx=lay.u_idx, act=act,
        line_off=lay.line_off, line_len=lay.line_len, line_cell=lay.line_cell,
        line_source=graph.source[lay.heads].astype(np.int64), write=write,
        sum_off=sum_off, n_send=n_send, sum_block=summers, term_off=term_off, terms=sum_terms,
        out_off=box.out_off, out=out, out_links=box.out_links, out_block=box.out_block,
        in_off=lay.in_off, in_link=links, in_latency=sent.latency[links], in_from=box.in_from,
        in_source_node=sent.sender, term_cells=term_cells.astype(np.int64),
        gain_blocks=np.bincount(node[gains], minlength=N),
        in_retimed=sent.retimed if sent.retimed.any() else None,
        in_composed=sent.composed if sent.composed.any() else None)
