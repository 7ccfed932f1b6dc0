"""The table-driven C variant for large networks: one generic pair of step functions (node_generic.c)
that runs any node from its rows of coefficient and index tables, so 10^4 nodes give a handful of
files. Every node still owns a disjoint slice of the ring-buffer storage (cells and line heads);
the tables are const, split over three files (offsets, operand codes, coefficients) so that make -j
compiles them at once.

Operands are encoded as index << 3 | kind (kinds as in program.py: x_local, w_local, inbox, outbox,
summer, delay line); a delay-line operand also carries the depth of the cell it reads. Sums run left
to right in program order, like the per-node variant, so both give bit-identical results."""

from __future__ import annotations

import numpy as np

from mesocircuit.ccode.cfmt import BANNER, Real, c_array, preamble
from mesocircuit.ccode.program import NONE, NodePrograms, Terms
from mesocircuit.core.errors import SizeError

__all__ = ["emit_table", "table_bytes_per_node"]

_IDX_LIMIT = 1 << 29


def _ops(t: Terms) -> np.ndarray:
    if t.size and int(t.idx.max()) >= _IDX_LIMIT:
        raise SizeError(f"a node program indexes {int(t.idx.max()):,} slots; the table-driven code addresses "
                        f"at most {_IDX_LIMIT:,} per node; use --variant per-node")
    kind = np.where(t.kind == NONE, 7, t.kind).astype(np.uint64)
    return (t.idx.astype(np.uint64) << np.uint64(3)) | kind


def table_bytes_per_node(prog: NodePrograms, real: Real) -> np.ndarray:
    """Bytes of const tables each node's rows take (coefficients, operand codes, depths, offsets)."""
    per_term = real.nbytes + 4 + 2
    sums = np.diff(prog.sum_off)
    terms = np.diff(prog.term_off[prog.sum_off])
    lines = np.diff(prog.line_off)
    outs = np.diff(prog.out_off)
    acts = np.diff(prog.u_off)
    node_rows = 4 * 5          # offsets: lines, summers, send count, outbox, actuators
    return (terms + outs + acts + lines) * per_term + lines * 8 + sums * 8 + node_rows


def emit_table(prog: NodePrograms, real: Real) -> dict[str, str]:
    """{file name: text}: mesocircuit_nodes.h, the three table files and node_generic.c."""
    N = prog.n_nodes
    u32 = "uint32_t"
    max_lines = max(1, int(np.diff(prog.line_off).max(initial=0)))
    max_sums = max(1, int(np.diff(prog.sum_off).max(initial=0)))
    head = [BANNER, '#include "mesocircuit_nodes.h"\n']
    offsets = head + ["/* per-node offsets of the generic controller step (node_generic.c) */\n",
                      c_array("const", u32, "mc_line_off", prog.line_off),
                      c_array("const", u32, "mc_line_len", prog.line_len),
                      c_array("const", u32, "mc_line_cell", prog.line_cell),
                      c_array("const", u32, "mc_sum_off", prog.sum_off),
                      c_array("const", u32, "mc_n_send", prog.n_send),
                      c_array("const", u32, "mc_term_off", prog.term_off),
                      c_array("const", u32, "mc_term_cells", prog.term_cells),
                      c_array("const", u32, "mc_node_out_off", prog.out_off),
                      c_array("const", u32, "mc_node_u_off", prog.u_off)]
    ops = head + ["/* operand codes (index << 3 | kind) and cell depths of every term */\n"]
    coefs = head + ["/* coefficients of every term (exact: shortest round-trip literals) */\n"]
    for name, t in (("term", prog.terms), ("out", prog.out), ("act", prog.act), ("write", prog.write)):
        ops.append(c_array("const", u32, f"mc_{name}_op", _ops(t)))
        ops.append(c_array("const", "uint16_t", f"mc_{name}_depth", t.depth))
        coefs.append(c_array("const", "mc_real", f"mc_{name}_coef", t.coef, real))
    header = f"""{BANNER}#ifndef MESOCIRCUIT_NODES_H
#define MESOCIRCUIT_NODES_H
{preamble(real)}
/* Table-driven controllers of {N} nodes. Node i's step t is two calls:
     mc_send(i, x_local, w_local, inbox, outbox)   the signals its links carry at t
     mc_step(i, x_local, w_local, inbox, outbox, u_local)   its actuator commands; advances its lines
   with the same slot meanings as the per-node variant's node_i_send / node_i_step: x_local[k],
   w_local[k] = state mc_x_idx[mc_x_off[i] + k] (network.h) and its disturbance; inbox slots in
   link order (network.c); u_local[k] = actuator mc_u_idx[mc_u_off[i] + k]. resources.json lists
   every node's sizes. The ring buffers of node i are cells mc_line_cell[l] .. + mc_line_len[l] - 1
   of its lines l = mc_line_off[i] .. mc_line_off[i + 1] - 1; nothing else is written. */

#define MC_NODES {N}
#define MC_CELLS {prog.n_cells}
#define MC_LINES {prog.line_len.size}
#define MC_MAX_LINES {max_lines}
#define MC_MAX_SUMS {max_sums}
#define MC_KIND(op) ((op) & 7u)
#define MC_INDEX(op) ((op) >> 3)
enum {{ MC_X = 0, MC_W = 1, MC_IN = 2, MC_OUT = 3, MC_SUM = 4, MC_CELL = 5, MC_NONE = 7 }};

extern const uint32_t mc_line_off[], mc_line_len[], mc_line_cell[], mc_sum_off[], mc_n_send[], mc_term_off[];
extern const uint32_t mc_term_cells[];
extern const mc_real mc_term_coef[], mc_out_coef[], mc_act_coef[], mc_write_coef[];
extern const uint32_t mc_term_op[], mc_out_op[], mc_act_op[], mc_write_op[], mc_node_out_off[], mc_node_u_off[];
extern const uint16_t mc_term_depth[], mc_out_depth[], mc_act_depth[], mc_write_depth[];

void mc_send(int node, const mc_real *x_local, const mc_real *w_local, const mc_real *inbox, mc_real *outbox);
void mc_step(int node, const mc_real *x_local, const mc_real *w_local, const mc_real *inbox,
             const mc_real *outbox, mc_real *u_local);
#endif
"""
    generic = _GENERIC.replace("@CELLS@", str(max(1, prog.n_cells))).replace("@LINES@", str(max(1, prog.line_len.size)))
    generic = generic.replace("@NCELLS@", str(prog.n_cells))
    return {"mesocircuit_nodes.h": header, "node_offsets.c": "\n".join(offsets), "node_ops.c": "\n".join(ops),
            "node_coefs.c": "\n".join(coefs), "node_generic.c": generic}


_GENERIC = BANNER + """/* the generic controller step: runs node `node` from its rows of the const tables */
#include "mesocircuit_nodes.h"

static mc_real mc_cells[@CELLS@];   /* every node's ring buffers, @NCELLS@ cells, one disjoint slice per node */
static uint16_t mc_head[@LINES@];   /* write position of every line */

typedef struct {
    const mc_real *base[5];             /* x_local, w_local, inbox, outbox, summers */
    mc_real *line[MC_MAX_LINES];        /* the node's lines: first cell, length, write position */
    unsigned len[MC_MAX_LINES], pos[MC_MAX_LINES];
} mc_frame;

static void mc_enter(mc_frame *f, int node, const mc_real *x_local, const mc_real *w_local,
                     const mc_real *inbox, const mc_real *outbox)
{
    uint32_t l, l0 = mc_line_off[node];
    f->base[MC_X] = x_local;
    f->base[MC_W] = w_local;
    f->base[MC_IN] = inbox;
    f->base[MC_OUT] = outbox;
    for (l = l0; l < mc_line_off[node + 1]; ++l) {
        f->line[l - l0] = mc_cells + mc_line_cell[l];
        f->len[l - l0] = mc_line_len[l];
        f->pos[l - l0] = mc_head[l];
    }
}

static mc_real mc_cell(const mc_frame *f, uint32_t l, unsigned depth)
{
    return f->line[l][MC_AT(f->pos[l], depth, f->len[l])];
}

static mc_real mc_load(const mc_frame *f, uint32_t op, unsigned depth)
{
    uint32_t kind = MC_KIND(op), idx = MC_INDEX(op);
    if (kind == MC_CELL)
        return mc_cell(f, idx, depth);
    if (kind == MC_NONE)
        return (mc_real)0;
    return f->base[kind][idx];
}

/* summers first .. last - 1 of the node: the direct terms, then (from mc_term_cells) the cell terms */
static void mc_sums(const mc_frame *f, mc_real *sums, uint32_t first, uint32_t last, uint32_t local0)
{
    uint32_t s, e;
    for (s = first; s < last; ++s) {
        uint32_t a = mc_term_off[s], c = mc_term_cells[s], b = mc_term_off[s + 1];
        mc_real acc = (mc_real)0;
        if (a < c) {
            uint32_t op = mc_term_op[a];
            acc = mc_term_coef[a] * f->base[MC_KIND(op)][MC_INDEX(op)];
            for (e = a + 1; e < c; ++e) {
                op = mc_term_op[e];
                acc += mc_term_coef[e] * f->base[MC_KIND(op)][MC_INDEX(op)];
            }
        }
        for (e = c; e < b; ++e) {
            mc_real v = mc_term_coef[e] * mc_cell(f, MC_INDEX(mc_term_op[e]), mc_term_depth[e]);
            acc = e == a ? v : acc + v;
        }
        sums[s - local0] = acc;
    }
}

void mc_send(int node, const mc_real *x_local, const mc_real *w_local, const mc_real *inbox, mc_real *outbox)
{
    mc_frame f;
    mc_real sums[MC_MAX_SUMS];
    uint32_t s0 = mc_sum_off[node], o;
    mc_enter(&f, node, x_local, w_local, inbox, 0);
    f.base[MC_SUM] = sums;
    mc_sums(&f, sums, s0, s0 + mc_n_send[node], s0);
    for (o = mc_node_out_off[node]; o < mc_node_out_off[node + 1]; ++o)
        outbox[o - mc_node_out_off[node]] = mc_out_coef[o] * mc_load(&f, mc_out_op[o], mc_out_depth[o]);
}

void mc_step(int node, const mc_real *x_local, const mc_real *w_local, const mc_real *inbox,
             const mc_real *outbox, mc_real *u_local)
{
    mc_frame f;
    mc_real sums[MC_MAX_SUMS];
    uint32_t s0 = mc_sum_off[node], l0 = mc_line_off[node], a, l;
    mc_enter(&f, node, x_local, w_local, inbox, outbox);
    f.base[MC_SUM] = sums;
    mc_sums(&f, sums, s0 + mc_n_send[node], mc_sum_off[node + 1], s0);
    for (a = mc_node_u_off[node]; a < mc_node_u_off[node + 1]; ++a)
        u_local[a - mc_node_u_off[node]] = mc_act_coef[a] * mc_load(&f, mc_act_op[a], mc_act_depth[a]);
    for (l = l0; l < mc_line_off[node + 1]; ++l) {
        unsigned p = f.pos[l - l0];
        f.line[l - l0][p] = mc_write_coef[l] * mc_load(&f, mc_write_op[l], mc_write_depth[l]);
        mc_head[l] = (uint16_t)(p + 1u == f.len[l - l0] ? 0u : p + 1u);
    }
}
"""
