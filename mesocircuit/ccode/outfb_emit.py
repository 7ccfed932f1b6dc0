"""The C text of the output-feedback controller (ccode/outfb.py): its header, the two-phase step over ring buffers
of beta and y as per-node straight-line code or one loop over gain tables, the closed-loop harness with the plant
driven by w and v, and the Makefile."""

from __future__ import annotations

import scipy.sparse as sp

from mesocircuit.ccode.cfmt import BANNER, Real, c_array, literal
from mesocircuit.ccode.outfb_tables import DST_BETA, DST_U, SRC_BETA

__all__ = ["emit_outfb", "OUTFB_BINARY", "CFLAGS"]

OUTFB_BINARY = "outfb_loop"
CFLAGS = "-O2 -std=c99 -Wall -Wextra -Werror"


def emit_outfb(t: dict, real: Real, variant: str, plant, T: int) -> dict:
    """{file name: text} of the controller in `variant` ("per-node" or "table") over the tables `t`
    (codegen/outfb_tables.outfb_tables), its harness with `plant` and the Makefile."""
    n, m, p = plant.n_states, plant.n_inputs, t["C"].shape[0]
    files = {"outfb_controller.h": _header(t, real, T, n, m, p)}
    files.update(_per_node_controller(t, real) if variant == "per-node" else _table_controller(t, real))
    files["outfb_loop.c"] = _harness(plant, t["C"], real)
    files["Makefile"] = _makefile(sorted(name for name in files if name.endswith(".c")))
    return files


def _header(t: dict, real: Real, T: int, n: int, m: int, p: int) -> str:
    return (BANNER + "#ifndef OUTFB_CONTROLLER_H\n#define OUTFB_CONTROLLER_H\n#include <stdint.h>\n"
            f"#define OUTFB_N_STATES {n}\n#define OUTFB_N_INPUTS {m}\n#define OUTFB_N_SENSORS {p}\n"
            f"#define OUTFB_N_NODES {t['n_nodes']}\n#define OUTFB_HORIZON {T}\n#define OUTFB_DEPTH {T + 1}\n"
            f"/* the controller's number type ({'--float32' if real.float32 else 'IEEE double'}); the plant, y and u "
            f"stay double */\ntypedef {real.c_type} outfb_real;\n"
            "/* one step at time t: y (p sensors, noise included) in, u (m actuators) out */\n"
            "void outfb_step(long t, const double *y, double *u);\nvoid outfb_reset(void);\n#endif\n")


# the histories and the step, shared by both variants; {phases} runs every node's phase 1, then phase 2
_STEP = """
outfb_real outfb_beta_hist[OUTFB_DEPTH][OUTFB_N_STATES > 0 ? OUTFB_N_STATES : 1];
outfb_real outfb_y_hist[OUTFB_DEPTH][OUTFB_N_SENSORS > 0 ? OUTFB_N_SENSORS : 1];
static outfb_real u_sum[OUTFB_N_INPUTS > 0 ? OUTFB_N_INPUTS : 1];

void outfb_reset(void) {{ memset(outfb_beta_hist, 0, sizeof outfb_beta_hist); memset(outfb_y_hist, 0, sizeof outfb_y_hist); }}

void outfb_step(long t, const double *y, double *u) {{
    long slot = t % OUTFB_DEPTH;
    for (int q = 0; q < OUTFB_N_SENSORS; ++q) outfb_y_hist[slot][q] = (outfb_real)y[q];
    for (int i = 0; i < OUTFB_N_STATES; ++i) outfb_beta_hist[slot][i] = 0;
    for (int p = 0; p < OUTFB_N_INPUTS; ++p) u_sum[p] = 0;
{phases}
    for (int p = 0; p < OUTFB_N_INPUTS; ++p) u[p] = (double)u_sum[p];
}}
"""

# the ring-buffer slot of the value written `lag` steps before t (0 <= lag < OUTFB_DEPTH; zero before t = 0: the
# buffers start zeroed and a slot is first written at its own step)
_SLOT = "#define OUTFB_SLOT(t, lag) ((int)(((t) - (lag)) % OUTFB_DEPTH + OUTFB_DEPTH) % OUTFB_DEPTH)\n"


def _table_controller(t: dict, real: Real) -> dict:
    ctrl = (BANNER + "#include <string.h>\n#include \"outfb_controller.h\"\n" + _SLOT
            + c_array("static const", "int64_t", "node_gains", t["offsets"])
            + c_array("static const", "int32_t", "g_dst", t["dst"])
            + c_array("static const", "int8_t", "g_src_kind", t["src_kind"])
            + c_array("static const", "int32_t", "g_src", t["src"])
            + c_array("static const", "int32_t", "g_lag", t["lag"])
            + c_array("static const", "outfb_real", "g_val", t["value"], real)
            + """
extern outfb_real outfb_beta_hist[OUTFB_DEPTH][OUTFB_N_STATES > 0 ? OUTFB_N_STATES : 1];
extern outfb_real outfb_y_hist[OUTFB_DEPTH][OUTFB_N_SENSORS > 0 ? OUTFB_N_SENSORS : 1];

/* the value a gain reads: beta_j or y_q, `lag` steps ago */
static outfb_real operand(long t, int64_t g) {
    int slot = OUTFB_SLOT(t, g_lag[g]);
    return g_src_kind[g] == 0 ? outfb_beta_hist[slot][g_src[g]] : outfb_y_hist[slot][g_src[g]];
}

/* phase 1 at one node: its beta summers (R and N gains, edge sign -1), from lags >= 1 only */
static void node_beta(long t, int node, outfb_real *beta) {
    for (int64_t g = node_gains[node]; g < node_gains[node + 1]; ++g)
        beta[g_dst[g]] -= g_val[g] * operand(t, g);
}

/* phase 2 at one node: its actuator summers (M gains on beta, L gains on y) */
static void node_u(long t, int node, outfb_real *u) {
    const int64_t *at = node_gains + OUTFB_N_NODES + 1;
    for (int64_t g = at[node]; g < at[node + 1]; ++g)
        u[g_dst[g]] += g_val[g] * operand(t, g);
}
""" + _STEP.format(phases="    for (int node = 0; node < OUTFB_N_NODES; ++node) node_beta(t, node, outfb_beta_hist[slot]);\n"
                           "    for (int node = 0; node < OUTFB_N_NODES; ++node) node_u(t, node, u_sum);"))
    return {"outfb_controller.c": ctrl}


def _node_source(t: dict, real: Real, i: int) -> str:
    """outfb_node_<i>.c: node i's two phases as straight-line code, its gains in table order."""
    lines = [BANNER, f"/* node {i}: phase 1 forms its beta_i (R and N gains), phase 2 its u_p (M and L gains) */\n",
             "#include \"outfb_nodes.h\"\n"]
    for phase, name, arg, op in ((DST_BETA, "beta", "beta", "-="), (DST_U, "u", "u", "+=")):
        a, b = (int(v) for v in t["offsets"][phase * (t["n_nodes"] + 1) + i:phase * (t["n_nodes"] + 1) + i + 2])
        body = []
        for g in range(a, b):
            hist = "OUTFB_BETA" if t["src_kind"][g] == SRC_BETA else "OUTFB_Y"
            body.append(f"    {arg}[{int(t['dst'][g])}] {op} {literal(float(t['value'][g]), real)} * "
                        f"{hist}(t, {int(t['lag'][g])}, {int(t['src'][g])});  "
                        f"/* {t['letter'][g]}({int(t['k'][g])}) */")
        if not body:
            body = ["    (void)t;", f"    (void){arg};"]
        lines.append(f"\nvoid outfb_node_{i}_{name}(long t, outfb_real *{arg})\n{{\n" + "\n".join(body) + "\n}\n")
    return "".join(lines)


def _per_node_controller(t: dict, real: Real) -> dict:
    N = t["n_nodes"]
    protos = "".join(f"void outfb_node_{i}_beta(long t, outfb_real *beta);\n"
                     f"void outfb_node_{i}_u(long t, outfb_real *u);\n" for i in range(N))
    nodes_h = (BANNER + "#ifndef OUTFB_NODES_H\n#define OUTFB_NODES_H\n#include \"outfb_controller.h\"\n" + _SLOT
               + "extern outfb_real outfb_beta_hist[OUTFB_DEPTH][OUTFB_N_STATES > 0 ? OUTFB_N_STATES : 1];\n"
               "extern outfb_real outfb_y_hist[OUTFB_DEPTH][OUTFB_N_SENSORS > 0 ? OUTFB_N_SENSORS : 1];\n"
               "/* beta_j and y_q `lag` steps before t */\n"
               "#define OUTFB_BETA(t, lag, j) outfb_beta_hist[OUTFB_SLOT(t, lag)][j]\n"
               "#define OUTFB_Y(t, lag, q) outfb_y_hist[OUTFB_SLOT(t, lag)][q]\n"
               "/* every node's two phases: beta summers (phase 1), then actuator summers (phase 2) */\n"
               + protos + "#endif\n")
    table = lambda name: ("static void (*const node_" + name + f"[{max(N, 1)}])(long, outfb_real *) = {{\n    "   # noqa: E731
                          + ",\n    ".join(f"outfb_node_{i}_{name}" for i in range(N)) + "\n};\n") if N else ""
    ctrl = (BANNER + "#include <string.h>\n#include \"outfb_nodes.h\"\n" + table("beta") + table("u")
            + _STEP.format(phases="    for (int node = 0; node < OUTFB_N_NODES; ++node) node_beta[node](t, outfb_beta_hist[slot]);\n"
                                  "    for (int node = 0; node < OUTFB_N_NODES; ++node) node_u[node](t, u_sum);"))
    files = {"outfb_nodes.h": nodes_h, "outfb_controller.c": ctrl}
    files.update({f"outfb_node_{i}.c": _node_source(t, real, i) for i in range(N)})
    return files


def _harness(plant, C, real: Real) -> str:
    dbl = Real(False)   # the plant always runs in double
    return (BANNER + "#include <stdio.h>\n#include <stdlib.h>\n#include <string.h>\n#include \"outfb_controller.h\"\n"
            + _csr_tables("A", plant.A, dbl) + _csr_tables("B", plant.B, dbl) + _csr_tables("C", C, dbl)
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
    if (!from_stdin && argc < 4) {
        fprintf(stderr, "usage: %s w J STEPS | v Q STEPS | --stdin STEPS\\n", argv[0]);
        return 2;
    }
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
    static double u[OUTFB_N_INPUTS > 0 ? OUTFB_N_INPUTS : 1];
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


def _csr_tables(name: str, M, real: Real) -> str:
    M = sp.csr_array(M)
    return "".join([c_array("static const", "int64_t", f"{name}_ptr", M.indptr),
                    c_array("static const", "int32_t", f"{name}_col", M.indices),
                    c_array("static const", real.c_type, f"{name}_val", M.data, real)])


def _makefile(sources: list) -> str:
    objs = " ".join(name[:-2] + ".o" for name in sources)
    heads = "outfb_controller.h" + (" outfb_nodes.h" if any(s.startswith("outfb_node_") for s in sources) else "")
    return (f"CC ?= cc\nCFLAGS ?= {CFLAGS}\nOBJS = {objs}\n\n{OUTFB_BINARY}: $(OBJS)\n"
            f"\t$(CC) $(CFLAGS) -o {OUTFB_BINARY} $(OBJS) -lm\n\n$(OBJS): {heads}\n\n.c.o:\n\t$(CC) $(CFLAGS) -c -o $@ $<\n\n"
            f"clean:\n\trm -f {OUTFB_BINARY} $(OBJS)\n\n.PHONY: clean\n")
