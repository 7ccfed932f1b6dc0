"""C99 for the output-feedback controller (DESIGN.md section 9; realizations/output_feedback.py): the gains the
compiled graph holds, read back through the realization, as per-node tables, one step of every node's
controller in two phases, and a closed-loop harness whose plant takes the process noise w and the
measurement noise v, so that impulses in w reproduce R, M and impulses in v reproduce N, L.

Phase 1 (every node): beta_i(t) = - sum R(k)[i, j] beta_j(t+1-k) - sum N(k)[i, q] y_q(t-k), reading lags >= 1
only (R from k = 2, N from k = 1), so no node waits for another's phase 1. Phase 2 (every node):
u_p(t) = sum M(k)[p, j] beta_j(t+1-k) + sum L(k)[p, q] y_q(t-k), which reads this step's beta_j (M(1)) and
y_q (L(0)) from phase 1 and the sensors. Histories are ring buffers of depth T + 1 over beta and y.

Files: outfb_controller.h / .c (tables and `outfb_step`), outfb_loop.c (harness: `outfb_loop w J STEPS`,
`outfb_loop v Q STEPS` for unit impulses w(0) = e_J / v(0) = e_Q, `outfb_loop --stdin STEPS` reading n values
of w then p values of v per step; prints x(t) then u(t) per line, t = 0..STEPS-1), Makefile.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from mesocircuit.codegen.cfmt import BANNER, Real, c_array
from mesocircuit.errors import InputError

__all__ = ["generate_outfb", "write_outfb", "run_outfb_binary", "OUTFB_BINARY"]

OUTFB_BINARY = "outfb_loop"
_DST_BETA, _DST_U = 0, 1
_SRC_BETA, _SRC_Y = 0, 1


def _graph_of(compiled):
    from mesocircuit.graph.ir import SignalGraph
    from mesocircuit.realizations.output_feedback import CompiledOutputFeedback

    graph = compiled.graph if isinstance(compiled, CompiledOutputFeedback) else compiled
    if not isinstance(graph, SignalGraph):
        raise InputError(f"output-feedback codegen needs a CompiledOutputFeedback (compile_output_feedback) or its "
                         f"SignalGraph, got {type(compiled).__name__}")
    return graph


def _tables(graph):
    """The gains as flat arrays sorted by (phase, owning node): dst kind/index, src kind/index, lag, value."""
    from mesocircuit.realizations.base import realization_of_graph
    from mesocircuit.realizations.output_feedback import L_, M_, N_, R_, measurement_of_graph

    real = realization_of_graph(graph, "output-feedback codegen")
    if not hasattr(real, "statespace_of_graph"):
        raise InputError("this graph is not an output-feedback controller; use `mesocircuit codegen` for state "
                         "feedback")
    g = real.read_gains(graph)
    C, _ = measurement_of_graph(graph)
    plant = graph.plant
    into_beta = (g.matrix == R_) | (g.matrix == N_)
    on_beta = (g.matrix == R_) | (g.matrix == M_)
    dst_kind = np.where(into_beta, _DST_BETA, _DST_U)
    src_kind = np.where(on_beta, _SRC_BETA, _SRC_Y)
    lag = np.where(on_beta, g.k - 1, g.k).astype(np.int64)
    owner = np.where(into_beta, plant.state_node[np.minimum(g.row, plant.n_states - 1)],
                     plant.actuator_node[np.minimum(g.row, plant.n_inputs - 1)]).astype(np.int64)
    order = np.lexsort((g.col, g.row, owner, dst_kind))
    n_nodes = int(graph.n_nodes)
    # per phase and node, the range of its gains: offsets[phase * (N + 1) + node]
    offsets = np.zeros(2 * (n_nodes + 1), dtype=np.int64)
    for phase in (_DST_BETA, _DST_U):
        counts = np.bincount(owner[dst_kind == phase], minlength=n_nodes)
        start = int(np.count_nonzero(dst_kind < phase))
        offsets[phase * (n_nodes + 1):(phase + 1) * (n_nodes + 1)] = start + np.r_[0, np.cumsum(counts)]
    return dict(dst_kind=dst_kind[order], dst=g.row[order].astype(np.int64), src_kind=src_kind[order],
                src=g.col[order].astype(np.int64), lag=lag[order], value=g.value[order].astype(float),
                offsets=offsets, C=sp.csr_array(C), n_nodes=n_nodes)


def _csr_tables(name: str, M, real: Real) -> str:
    M = sp.csr_array(M)
    return "".join([c_array("static const", "int64_t", f"{name}_ptr", M.indptr),
                    c_array("static const", "int32_t", f"{name}_col", M.indices),
                    c_array("static const", real.c_type, f"{name}_val", M.data, real)])


def generate_outfb(compiled) -> dict:
    """{file name: text} of the output-feedback controller and its closed-loop harness."""
    graph = _graph_of(compiled)
    T = int(graph.provenance.horizon)
    t = _tables(graph)
    real = Real(False)
    plant = graph.plant
    n, m, p = plant.n_states, plant.n_inputs, t["C"].shape[0]
    depth = T + 1
    header = (BANNER + "#ifndef OUTFB_CONTROLLER_H\n#define OUTFB_CONTROLLER_H\n#include <stdint.h>\n"
              f"#define OUTFB_N_STATES {n}\n#define OUTFB_N_INPUTS {m}\n#define OUTFB_N_SENSORS {p}\n"
              f"#define OUTFB_N_NODES {t['n_nodes']}\n#define OUTFB_HORIZON {T}\n#define OUTFB_DEPTH {depth}\n"
              "/* one step at time t: y (p sensors, noise included) in, u (m actuators) out */\n"
              "void outfb_step(long t, const double *y, double *u);\nvoid outfb_reset(void);\n#endif\n")
    ctrl = (BANNER + "#include <string.h>\n#include \"outfb_controller.h\"\n"
            + c_array("static const", "int64_t", "node_gains", t["offsets"])
            + c_array("static const", "int32_t", "g_dst", t["dst"])
            + c_array("static const", "int8_t", "g_src_kind", t["src_kind"])
            + c_array("static const", "int32_t", "g_src", t["src"])
            + c_array("static const", "int32_t", "g_lag", t["lag"])
            + c_array("static const", "double", "g_val", t["value"], real)
            + f"""
static double beta_hist[OUTFB_DEPTH][OUTFB_N_STATES > 0 ? OUTFB_N_STATES : 1];
static double y_hist[OUTFB_DEPTH][OUTFB_N_SENSORS > 0 ? OUTFB_N_SENSORS : 1];

void outfb_reset(void) {{ memset(beta_hist, 0, sizeof beta_hist); memset(y_hist, 0, sizeof y_hist); }}

/* the value a gain reads: beta_j or y_q, `lag` steps ago (zero before t = 0: the buffers start zeroed) */
static double operand(long t, int g) {{
    long slot = (t - g_lag[g]) % OUTFB_DEPTH;
    if (slot < 0) slot += OUTFB_DEPTH;
    return g_src_kind[g] == 0 ? beta_hist[slot][g_src[g]] : y_hist[slot][g_src[g]];
}}

/* phase 1 at one node: its beta summers (R and N gains, edge sign -1), from lags >= 1 only */
static void node_beta(long t, int node, double *beta) {{
    for (int64_t g = node_gains[node]; g < node_gains[node + 1]; ++g)
        beta[g_dst[g]] -= g_val[g] * operand(t, (int)g);
}}

/* phase 2 at one node: its actuator summers (M gains on beta, L gains on y) */
static void node_u(long t, int node, double *u) {{
    const int64_t *at = node_gains + OUTFB_N_NODES + 1;
    for (int64_t g = at[node]; g < at[node + 1]; ++g)
        u[g_dst[g]] += g_val[g] * operand(t, (int)g);
}}

void outfb_step(long t, const double *y, double *u) {{
    long slot = t % OUTFB_DEPTH;
    for (int q = 0; q < OUTFB_N_SENSORS; ++q) y_hist[slot][q] = y[q];
    for (int i = 0; i < OUTFB_N_STATES; ++i) beta_hist[slot][i] = 0.0;
    for (int node = 0; node < OUTFB_N_NODES; ++node) node_beta(t, node, beta_hist[slot]);
    for (int p = 0; p < OUTFB_N_INPUTS; ++p) u[p] = 0.0;
    for (int node = 0; node < OUTFB_N_NODES; ++node) node_u(t, node, u);
}}
""")
    loop = (BANNER + "#include <stdio.h>\n#include <stdlib.h>\n#include <string.h>\n#include \"outfb_controller.h\"\n"
            + _csr_tables("A", plant.A, real) + _csr_tables("B", plant.B, real) + _csr_tables("C", t["C"], real)
            + """
static void csr_mul_add(const int64_t *ptr, const int32_t *col, const double *val, int rows, const double *in,
                        double *out) {
    for (int r = 0; r < rows; ++r)
        for (int64_t e = ptr[r]; e < ptr[r + 1]; ++e) out[r] += val[e] * in[col[e]];
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: %s w J STEPS | v Q STEPS | --stdin STEPS\\n", argv[0]);
        return 2;
    }
    int from_stdin = strcmp(argv[1], "--stdin") == 0;
    long steps = atol(argv[from_stdin ? 2 : 3]);
    int which = from_stdin ? -1 : atoi(argv[2]);
    char source = from_stdin ? 's' : argv[1][0];
    if (!from_stdin && ((source == 'w' && (which < 0 || which >= OUTFB_N_STATES)) ||
                        (source == 'v' && (which < 0 || which >= OUTFB_N_SENSORS)) || (source != 'w' && source != 'v'))) {
        fprintf(stderr, "%s: the impulse must be w J (0 <= J < %d) or v Q (0 <= Q < %d)\\n", argv[0],
                OUTFB_N_STATES, OUTFB_N_SENSORS);
        return 2;
    }
    static double x[OUTFB_N_STATES], xn[OUTFB_N_STATES], w[OUTFB_N_STATES];
    static double y[OUTFB_N_SENSORS > 0 ? OUTFB_N_SENSORS : 1], v[OUTFB_N_SENSORS > 0 ? OUTFB_N_SENSORS : 1];
    static double u[OUTFB_N_INPUTS];
    outfb_reset();
    for (long t = 0; t < steps; ++t) {
        memset(w, 0, sizeof w);
        memset(v, 0, sizeof v);
        if (from_stdin) {
            for (int i = 0; i < OUTFB_N_STATES; ++i) if (scanf("%lf", &w[i]) != 1) return 3;
            for (int q = 0; q < OUTFB_N_SENSORS; ++q) if (scanf("%lf", &v[q]) != 1) return 3;
        } else if (t == 0) {
            if (source == 'w') w[which] = 1.0; else v[which] = 1.0;
        }
        /* y(t) = C x(t) + v(t); u(t) from the controller; x(t+1) = A x(t) + B u(t) + w(t) */
        for (int q = 0; q < OUTFB_N_SENSORS; ++q) y[q] = v[q];
        csr_mul_add(C_ptr, C_col, C_val, OUTFB_N_SENSORS, x, y);
        outfb_step(t, y, u);
        for (int i = 0; i < OUTFB_N_STATES; ++i) printf(i ? " %.17g" : "%.17g", x[i]);
        for (int p = 0; p < OUTFB_N_INPUTS; ++p) printf(" %.17g", u[p]);
        printf("\\n");
        for (int i = 0; i < OUTFB_N_STATES; ++i) xn[i] = w[i];
        csr_mul_add(A_ptr, A_col, A_val, OUTFB_N_STATES, x, xn);
        csr_mul_add(B_ptr, B_col, B_val, OUTFB_N_STATES, u, xn);
        memcpy(x, xn, sizeof x);
    }
    return 0;
}
""")
    make = (f"CC ?= cc\nCFLAGS ?= -O2 -std=c99 -Wall -Wextra\n\n{OUTFB_BINARY}: outfb_loop.c outfb_controller.c "
            f"outfb_controller.h\n\t$(CC) $(CFLAGS) -o {OUTFB_BINARY} outfb_loop.c outfb_controller.c -lm\n\n"
            f"clean:\n\trm -f {OUTFB_BINARY}\n")
    return {"outfb_controller.h": header, "outfb_controller.c": ctrl, "outfb_loop.c": loop, "Makefile": make}


def write_outfb(compiled, out_dir) -> dict:
    """Write `generate_outfb`'s files into out_dir as one unit (mesocircuit.atomic_io); returns {path: text}."""
    from mesocircuit.atomic_io import atomic_write_all

    out_dir = Path(out_dir)
    files = generate_outfb(compiled)
    out_dir.mkdir(parents=True, exist_ok=True)
    payloads = {out_dir / name: text.encode() for name, text in files.items()}
    atomic_write_all(payloads)
    return payloads


def run_outfb_binary(folder, source: str, index: int, steps: int, n_states: int, n_inputs: int):
    """Build (make) and run the harness on one impulse; returns (x, u) arrays (steps x n, steps x m)."""
    from mesocircuit.codegen.build import require_compiler

    require_compiler()
    folder = Path(folder)
    if not (folder / OUTFB_BINARY).exists():
        subprocess.run(["make", "-s", "-C", str(folder), OUTFB_BINARY], check=True, capture_output=True, text=True)
    done = subprocess.run([str(folder / OUTFB_BINARY), source, str(index), str(steps)], check=True,
                          capture_output=True, text=True)
    out = np.array([[float(v) for v in line.split()] for line in done.stdout.splitlines()]).reshape(steps, -1)
    return out[:, :n_states], out[:, n_states:n_states + n_inputs]
