"""The per-node C variant: one file node_<i>.c per network node holding that node's delay lines
(static ring buffers, exactly the memory pass's cells) and its two straight-line step functions,
plus the header mesocircuit_nodes.h that documents every node's interface (the slots of x_local,
w_local, inbox, outbox and u_local), and the dispatch table the harness calls through.

Terms are summed left to right in the order of the node program, the same order the table-driven
variant loops in, so both variants produce bit-identical output (C99 without fast-math contracts
no multiply-add and reorders no sum)."""

from __future__ import annotations

import numpy as np

from mesocircuit.ccode.cfmt import BANNER, Real, literal, preamble
from mesocircuit.ccode.program import CELL, IN, NONE, OUT, SUM, W, X, NodePrograms
from mesocircuit.graph.ir import SignalGraph

__all__ = ["emit_per_node", "operand", "sum_expression"]


def operand(kind: int, idx: int, depth: int, line_len) -> str:
    if kind == X:
        return f"x_local[{idx}]"
    if kind == W:
        return f"w_local[{idx}]"
    if kind == IN:
        return f"inbox[{idx}]"
    if kind == OUT:
        return f"outbox[{idx}]"
    if kind == SUM:
        return f"s{idx}"
    if kind == CELL:
        return f"line{idx}[MC_AT(p{idx}, {depth}u, {int(line_len[idx])}u)]"
    raise ValueError(kind)


def sum_expression(coefs, kinds, idxs, depths, line_len, real: Real) -> str:
    """c0 * v0 + c1 * v1 - v2 ..., evaluated left to right (a -1 coefficient is written as '-')."""
    parts = []
    for q, (c, k, i, d) in enumerate(zip(coefs, kinds, idxs, depths)):
        v = operand(int(k), int(i), int(d), line_len)
        neg = c < 0 or (c == 0 and np.signbit(c))
        mag = abs(float(c))
        body = v if mag == 1.0 else f"{literal(mag, real)} * {v}"
        if q == 0:
            parts.append(("-" if neg else "") + body)
        else:
            wrap = "\n        " if q % 3 == 0 else " "
            parts.append(wrap + ("- " if neg else "+ ") + body)
    return "".join(parts) if parts else f"({real.c_type})0"


class _Node:
    """Slices of the flat program for one node, with the names used in comments."""

    def __init__(self, prog: NodePrograms, graph: SignalGraph, i: int):
        self.i = i
        self.prog, self.graph = prog, graph
        p = prog
        self.states = p.x_idx[p.x_off[i]:p.x_off[i + 1]]
        self.actuators = p.u_idx[p.u_off[i]:p.u_off[i + 1]]
        self.lines = np.arange(p.line_off[i], p.line_off[i + 1])
        self.line_len = p.line_len[self.lines]
        self.cells = int(self.line_len.sum())
        self.line_base = np.r_[0, np.cumsum(self.line_len)[:-1]].astype(np.int64)
        self.sums = np.arange(p.sum_off[i], p.sum_off[i + 1])
        self.n_send = int(p.n_send[i])
        self.outs = np.arange(p.out_off[i], p.out_off[i + 1])
        self.ins = np.arange(p.in_off[i], p.in_off[i + 1])

    def term_slice(self, s):
        a, b = self.prog.term_off[s], self.prog.term_off[s + 1]
        t = self.prog.terms
        return t.coef[a:b], t.kind[a:b], t.idx[a:b], t.depth[a:b]

    def in_comment(self, k) -> str:
        g = self.graph
        p = self.prog
        src_node = int(p.in_source_node[k])
        out = int(p.in_from[k])
        blk = int(p.out_block[out])
        what = g.block_name(blk) if blk >= 0 else _out_label(p, g, out)
        return f"from node {src_node}: {what} (latency {int(p.in_latency[k])})"


def _out_label(p: NodePrograms, g: SignalGraph, out: int) -> str:
    kind, idx = int(p.out.kind[out]), int(p.out.idx[out])
    node = int(np.searchsorted(p.out_off, out, side="right") - 1)
    if kind in (X, W):
        return f"{'x' if kind == X else 'w'}{int(p.x_idx[p.x_off[node] + idx])}"
    if kind == SUM:
        return g.block_name(int(p.sum_block[p.sum_off[node] + idx]))
    return f"line {idx} cell {int(p.out.depth[out])}"


def _header_doc(nd: _Node, p: NodePrograms, g: SignalGraph) -> list[str]:
    i = nd.i
    lines = [f"/* ---- node {i}: states {_list(nd.states)}, actuators {_list(nd.actuators)}; "
             f"{len(nd.lines)} delay lines, {nd.cells} cells"]
    for k, j in enumerate(nd.states):
        lines.append(f"   x_local[{k}], w_local[{k}]  state x{int(j)} and its disturbance w{int(j)}")
    for k in nd.ins:
        lines.append(f"   inbox[{k - p.in_off[i]}]   {nd.in_comment(k)}")
    for o in nd.outs:
        sent = int(p.out_links[o])
        where = f"sent on {sent} link(s)" if sent else "kept for node_%d_step" % i
        lines.append(f"   outbox[{o - p.out_off[i]}]  {_out_label(p, g, int(o))}, {where}")
    for k, a in enumerate(nd.actuators):
        lines.append(f"   u_local[{k}]  actuator u{int(a)}")
    lines[-1] += " */"
    return lines


def _list(arr) -> str:
    return "[" + ", ".join(str(int(v)) for v in arr) + "]"


def _function(nd: _Node, real: Real, phase: int) -> str:
    p, g, i = nd.prog, nd.graph, nd.i
    body: list[str] = []
    used_lines: set[int] = set()
    uses = {"x_local": False, "w_local": False, "inbox": False, "outbox": False}

    def note(kinds, idxs):
        for k, ix in zip(kinds, idxs):
            k = int(k)
            if k == CELL:
                used_lines.add(int(ix))
            name = {X: "x_local", W: "w_local", IN: "inbox", OUT: "outbox"}.get(k)
            if name:
                uses[name] = True

    sums = nd.sums[:nd.n_send] if phase == 1 else nd.sums[nd.n_send:]
    for s in sums:
        c, k, ix, d = nd.term_slice(s)
        note(k, ix)
        local = int(s - p.sum_off[i])
        body.append(f"    s{local} = {sum_expression(c, k, ix, d, nd.line_len, real)};"
                    f"  /* {g.block_name(int(p.sum_block[s]))} */")
    if phase == 1:
        for o in nd.outs:
            t = p.out
            note(t.kind[o:o + 1], t.idx[o:o + 1])
            expr = sum_expression(t.coef[o:o + 1], t.kind[o:o + 1], t.idx[o:o + 1], t.depth[o:o + 1],
                                  nd.line_len, real)
            body.append(f"    outbox[{o - p.out_off[i]}] = {expr};")
            uses["outbox"] = True
    else:
        a0 = p.u_off[i]
        for q in range(len(nd.actuators)):
            t = p.act
            j = a0 + q
            if int(t.kind[j]) == NONE:
                body.append(f"    u_local[{q}] = ({real.c_type})0;  /* no controller drives u{int(nd.actuators[q])} */")
                continue
            note(t.kind[j:j + 1], t.idx[j:j + 1])
            expr = sum_expression(t.coef[j:j + 1], t.kind[j:j + 1], t.idx[j:j + 1], t.depth[j:j + 1],
                                  nd.line_len, real)
            body.append(f"    u_local[{q}] = {expr};")
        if len(nd.lines):
            body.append("    /* every delay line takes this step's value into its oldest cell */")
        for q, line in enumerate(nd.lines):
            t = p.write
            note(t.kind[line:line + 1], t.idx[line:line + 1])
            used_lines.add(q)
            expr = sum_expression(t.coef[line:line + 1], t.kind[line:line + 1], t.idx[line:line + 1],
                                  t.depth[line:line + 1], nd.line_len, real)
            body.append(f"    line{q}[p{q}] = {expr};")
        for q in range(len(nd.lines)):
            body.append(f"    node_{i}_head[{q}] = (uint16_t)(p{q} + 1u == {int(nd.line_len[q])}u ? 0u : p{q} + 1u);")
    decl = []
    const = "const " if phase == 1 else ""
    for q in sorted(used_lines):
        src = int(p.line_source[nd.lines[q]])
        decl.append(f"    {const}mc_real *const line{q} = node_{i}_cells + {int(nd.line_base[q])};"
                    f"  /* {nd.line_len[q]} cells{'' if src < 0 else f', signal of state {src}'} */")
        decl.append(f"    const unsigned p{q} = node_{i}_head[{q}];")
    if len(sums):
        decl.append("    mc_real " + ", ".join(f"s{int(s - p.sum_off[i])}" for s in sums) + ";")
    voids = [f"    (void){name};" for name, used in uses.items() if not used
             and not (phase == 1 and name == "outbox")]
    if phase == 2 and not len(nd.actuators):
        voids.append("    (void)u_local;")
    if phase == 1:
        sig = (f"void node_{i}_send(const mc_real *x_local, const mc_real *w_local, const mc_real *inbox, "
               f"mc_real *outbox)")
        if not len(nd.outs):
            voids.append("    (void)outbox;")
    else:
        sig = (f"void node_{i}_step(const mc_real *x_local, const mc_real *w_local, const mc_real *inbox, "
               f"const mc_real *outbox, mc_real *u_local)")
    return sig + "\n{\n" + "\n".join(decl + voids + body) + "\n}\n"


def emit_per_node(prog: NodePrograms, graph: SignalGraph, real: Real) -> dict[str, str]:
    """{file name: text} for the header, one source per node, and the dispatch table."""
    files: dict[str, str] = {}
    header = [BANNER, "#ifndef MESOCIRCUIT_NODES_H\n#define MESOCIRCUIT_NODES_H\n", preamble(real), _INTERFACE_DOC]
    dispatch = [BANNER, '#include "mesocircuit_nodes.h"\n#include "network.h"\n']
    for i in range(prog.n_nodes):
        nd = _Node(prog, graph, i)
        header += _header_doc(nd, prog, graph)
        header.append(f"void node_{i}_send(const mc_real *x_local, const mc_real *w_local, const mc_real *inbox, "
                      f"mc_real *outbox);")
        header.append(f"void node_{i}_step(const mc_real *x_local, const mc_real *w_local, const mc_real *inbox, "
                      f"const mc_real *outbox, mc_real *u_local);\n")
        src = [BANNER, f"/* controller of network node {i}: its memory patch and its two step phases */\n",
               '#include "mesocircuit_nodes.h"\n']
        if nd.cells:
            src.append(f"static mc_real node_{i}_cells[{nd.cells}];  /* {len(nd.lines)} delay lines (ring buffers) */")
            src.append(f"static uint16_t node_{i}_head[{len(nd.lines)}];  /* write position of each line */\n")
        src.append(_function(nd, real, 1))
        src.append(_function(nd, real, 2))
        files[f"node_{i}.c"] = "\n".join(src)
    header.append("#endif\n")
    files["mesocircuit_nodes.h"] = "\n".join(header)
    n = prog.n_nodes
    dispatch.append("typedef void (*mc_send_fn)(const mc_real *, const mc_real *, const mc_real *, mc_real *);")
    dispatch.append("typedef void (*mc_step_fn)(const mc_real *, const mc_real *, const mc_real *, const mc_real *,"
                    " mc_real *);\n")
    dispatch.append(f"static const mc_send_fn send_of[{n}] = {{" + ", ".join(f"node_{i}_send" for i in range(n)) + "};")
    dispatch.append(f"static const mc_step_fn step_of[{n}] = {{" + ", ".join(f"node_{i}_step" for i in range(n)) + "};\n")
    dispatch.append("void mc_send(int node, const mc_real *x_local, const mc_real *w_local, const mc_real *inbox,"
                    " mc_real *outbox)\n{\n    send_of[node](x_local, w_local, inbox, outbox);\n}\n")
    dispatch.append("void mc_step(int node, const mc_real *x_local, const mc_real *w_local, const mc_real *inbox,"
                    " const mc_real *outbox, mc_real *u_local)\n{\n"
                    "    step_of[node](x_local, w_local, inbox, outbox, u_local);\n}\n")
    files["nodes_dispatch.c"] = "\n".join(dispatch)
    return files


_INTERFACE_DOC = """
/* Interface of every node's controller. Each node runs on its own: it reads only its own states,
   its own disturbance sensors and the messages its links deliver; it keeps its memory patch in
   static ring buffers of its own file (no heap, no recursion, nothing shared between nodes).

   One control step t of node i is two calls:
     node_i_send(x_local, w_local, inbox, outbox)
         x_local[k] = x_j(t) and w_local[k] = w_j(t) for the node's k-th state j (listed below);
         inbox holds the messages of latency >= 1 links (sent at step t - latency);
         writes outbox: the signals the node's links carry at step t (and values it reuses below).
     node_i_step(x_local, w_local, inbox, outbox, u_local)
         inbox now also holds the latency-0 messages of step t; outbox is this node's own send result;
         writes u_local[k] = u_p(t) for the node's k-th actuator p and advances the delay lines.
   A network delivers outbox slots to inbox slots, one message per link per step, each with its
   link's latency (closed_loop.c shows how; network.c lists the links). */
"""
