"""C99 for the output-feedback controller (conventions section 9; realizations/output_feedback.py): the gains the
compiled graph holds, read back through the realization, one step of every node's controller in two phases, and
a closed-loop harness whose plant takes the process noise w and the measurement noise v, so that impulses in w
reproduce R, M and impulses in v reproduce N, L.

Phase 1 (every node): beta_i(t) = - sum R(k)[i, j] beta_j(t+1-k) - sum N(k)[i, q] y_q(t-k), reading lags >= 1
only (R from k = 2, N from k = 1), so no node waits for another's phase 1. Phase 2 (every node):
u_p(t) = sum M(k)[p, j] beta_j(t+1-k) + sum L(k)[p, q] y_q(t-k), which reads this step's beta_j (M(1)) and
y_q (L(0)) from phase 1 and the sensors. Histories are ring buffers of depth T + 1 over beta and y. (A sensing
delay s is in the gains' support, M(k) = 0 for k <= s and L(k) = 0 for k < s: the C runs beta in real time.)

The choices are state feedback's (codegen/api.py), with the same meaning:
  variant   "per-node": one file outfb_node_<i>.c per network node with its two phases as straight-line code;
            "table": one generic loop over per-node gain tables; "auto": per-node up to PER_NODE_LIMIT nodes.
            Both sum every gain in the same order, so they print identical bytes.
  float32   the controller's gains, histories and sums are float (the plant, w, v and the printout stay
            double). A gain below the smallest normal float is written as 0 and counted (`float32_flushed`),
            one beyond the largest float is refused naming it; `codegen_outfb` builds and runs the harness on
            impulses in w and in v first and reports the single-precision error against the double-precision
            execution of the graph (`float32`).

Files: outfb_controller.h / .c (histories and `outfb_step`; the table variant's tables), outfb_nodes.h and
outfb_node_<i>.c (per-node variant), outfb_loop.c (harness: `outfb_loop w J STEPS`, `outfb_loop v Q STEPS` for
unit impulses w(0) = e_J / v(0) = e_Q, `outfb_loop --stdin STEPS` reading n values of w then p values of v per
step; prints x(t) then u(t) per line, t = 0..STEPS-1), Makefile, resources.json (variant, number type, gains,
and the float32 facts).
"""

from __future__ import annotations

import json
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from mesocircuit.codegen.cfmt import BANNER, Real, c_array, literal
from mesocircuit.core.errors import InputError, MesocircuitError

__all__ = ["generate_outfb", "write_outfb", "codegen_outfb", "run_outfb_binary", "outfb_float32_error",
           "GeneratedOutfb", "OUTFB_BINARY"]

OUTFB_BINARY = "outfb_loop"
CFLAGS = "-O2 -std=c99 -Wall -Wextra -Werror"
_DST_BETA, _DST_U = 0, 1
_SRC_BETA, _SRC_Y = 0, 1


def _graph_of(compiled):
    from mesocircuit.graph.ir import SignalGraph
    from mesocircuit.realizations.compile import CompiledController

    graph = compiled.graph if isinstance(compiled, CompiledController) else compiled
    if not isinstance(graph, SignalGraph):
        raise InputError(f"output-feedback codegen needs a CompiledController (compile_maps) or its "
                         f"SignalGraph, got {type(compiled).__name__}")
    return graph


def _tables(graph):
    """The gains as flat arrays sorted by (phase, owning node): dst kind/index, src kind/index, lag, value, and
    per gain its matrix letter, k and node (to name it)."""
    from mesocircuit.realizations.base import realization_of_graph
    from mesocircuit.realizations.output_feedback import measurement_of_graph
    from mesocircuit.realizations.output_feedback_loop import L_, M_, N_, R_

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
    # lags in real time (beta(t + 1 - k), y(t - k)): a sensing delay only zeroes early M and L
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
    letter = np.array(["R", "M", "N", "L"])[g.matrix.astype(np.int64)]
    return dict(dst_kind=dst_kind[order], dst=g.row[order].astype(np.int64), src_kind=src_kind[order],
                src=g.col[order].astype(np.int64), lag=lag[order], value=g.value[order].astype(float),
                owner=owner[order], letter=letter[order], k=g.k[order].astype(np.int64),
                offsets=offsets, C=sp.csr_array(C), n_nodes=n_nodes)


def _fit_float32(t: dict):
    """The tables with every gain below the smallest normal float set to 0 (and a precision.Flushed saying so,
    None if none was), or InputError naming the first gain beyond the largest float (or not finite)."""
    from mesocircuit.codegen.precision import FLOAT32_MAX, FLOAT32_TINY, Flushed

    mag = np.abs(t["value"])
    bad = np.flatnonzero(~(mag <= FLOAT32_MAX))
    if bad.size:
        q = int(bad[np.argmax(np.nan_to_num(mag[bad], nan=np.inf))])
        raise InputError(f"--float32: gain {t['letter'][q]}({int(t['k'][q])})[{int(t['dst'][q])}, {int(t['src'][q])}] "
                         f"= {float(t['value'][q]):.3g} at node {int(t['owner'][q])} is outside the range of float "
                         f"(|value| <= {FLOAT32_MAX:.3g}); generate double code (leave out --float32) or rescale the "
                         f"plant's states so that the gains are smaller")
    tiny = (mag > 0) & (mag < FLOAT32_TINY)
    if not tiny.any():
        return t, None
    flushed = Flushed(count=int(tiny.sum()), largest=float(mag[tiny].max()),
                      nodes=tuple(int(v) for v in np.unique(t["owner"][tiny])))
    return {**t, "value": np.where(tiny, 0.0, t["value"])}, flushed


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
    for phase, name, arg, op in ((_DST_BETA, "beta", "beta", "-="), (_DST_U, "u", "u", "+=")):
        a, b = (int(v) for v in t["offsets"][phase * (t["n_nodes"] + 1) + i:phase * (t["n_nodes"] + 1) + i + 2])
        body = []
        for g in range(a, b):
            hist = "OUTFB_BETA" if t["src_kind"][g] == _SRC_BETA else "OUTFB_Y"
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


@dataclass(frozen=True, eq=False)
class GeneratedOutfb:
    """The generated files ({name: text}), the variant chosen, the number type, the gains and nodes, what
    --float32 flushed to 0 (precision.Flushed.to_dict, None if nothing) and measured (`float32`: max_error, peak,
    relative_error, impulses, steps), and where the files were written."""

    files: dict
    variant: str
    real: str
    gains: int
    nodes: int
    float32: dict | None = None
    float32_flushed: dict | None = None
    out_dir: Path | None = None

    def report(self) -> dict:
        return {"schema": "mesocircuit.outfb-codegen/1", "variant": self.variant, "real": self.real,
                "gains": self.gains, "nodes": self.nodes, "float32": self.float32,
                "float32_flushed": self.float32_flushed}

    def summary(self, shown: str | None = None) -> str:
        """What the CLI prints: the head line and, with --float32, the flushed and measured lines in state
        feedback's words (codegen/resources.format_resources); `shown`: the folder as the user named it."""
        folder = shown if shown is not None else self.out_dir
        where = f" in {folder}" if folder else ""
        lines = [f"generated C99 for the output-feedback controller ({self.variant} variant, {self.real}): "
                 f"{len(self.files)} files{where}, {self.gains} gains, {self.nodes} nodes"]
        from mesocircuit.codegen.resources import float32_lines

        lines += float32_lines(self.float32_flushed, self.float32, inputs=" (w and v)")
        return "\n".join(lines)

    def summary_for(self, shown: str | None = None) -> str:
        """What `mesocircuit codegen` prints: the summary and how to build and run the w/v harness."""
        folder = shown if shown is not None else self.out_dir
        return "\n".join([self.summary(shown), f"  build: make -C {folder}   run: {folder}/{OUTFB_BINARY} w J STEPS | "
                                              f"v Q STEPS | --stdin STEPS (n values of w, then p of v, per step)"])


def _generate(compiled, variant: str, float32: bool) -> GeneratedOutfb:
    from mesocircuit.codegen.api import choose_variant

    graph = _graph_of(compiled)
    T = int(graph.provenance.horizon)
    t = _tables(graph)
    chosen = choose_variant(variant, t["n_nodes"])
    real = Real(float32)
    flushed = None
    if real.float32:
        t, flushed = _fit_float32(t)
    plant = graph.plant
    n, m, p = plant.n_states, plant.n_inputs, t["C"].shape[0]
    files = {"outfb_controller.h": _header(t, real, T, n, m, p)}
    files.update(_per_node_controller(t, real) if chosen == "per-node" else _table_controller(t, real))
    files["outfb_loop.c"] = _harness(plant, t["C"], real)
    files["Makefile"] = _makefile(sorted(name for name in files if name.endswith(".c")))
    code = GeneratedOutfb(files=files, variant=chosen, real="float32" if real.float32 else "double",
                          gains=int(t["value"].size), nodes=t["n_nodes"],
                          float32_flushed=None if flushed is None else flushed.to_dict())
    return _with_report(code)


def _with_report(code: GeneratedOutfb) -> GeneratedOutfb:
    from dataclasses import replace

    return replace(code, files={**code.files, "resources.json": json.dumps(code.report(), indent=1, sort_keys=True)
                                + "\n"})


def generate_outfb(compiled, variant: str = "auto", float32: bool = False) -> dict:
    """{file name: text} of the output-feedback controller and its closed-loop harness (`variant` and `float32` as
    for state feedback; module docstring), in memory; no float32 error is measured here (codegen_outfb does)."""
    return _generate(compiled, variant, float32).files


def codegen_outfb(compiled, out_dir, variant: str = "auto", float32: bool = False) -> GeneratedOutfb:
    """Generate and write the C into out_dir (created if missing) as one unit. With float32 the harness is first
    built and run in a scratch folder on impulses in w and in v (needs cc and make) and the single-precision error
    goes into resources.json and the summary; nothing is written when any step fails."""
    from dataclasses import replace

    from mesocircuit.io.atomic import atomic_write_all
    from mesocircuit.codegen.api import _check_out_dir

    out = _check_out_dir(out_dir)
    code = _generate(compiled, variant, float32)
    if float32:
        with tempfile.TemporaryDirectory(prefix="mesocircuit-outfb-") as tmp:
            for name, text in code.files.items():
                (Path(tmp) / name).write_text(text)
            code = _with_report(replace(code, float32=outfb_float32_error(tmp, _graph_of(compiled))))
    try:
        out.mkdir(exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create the folder: {exc.strerror or exc}") from None
    atomic_write_all({out / name: text.encode() for name, text in code.files.items()})
    return replace(code, out_dir=out)


def write_outfb(compiled, out_dir, variant: str = "auto", float32: bool = False) -> dict:
    """Write the files into out_dir as one unit (codegen_outfb); returns {path: bytes}."""
    code = codegen_outfb(compiled, out_dir, variant=variant, float32=float32)
    return {code.out_dir / name: text.encode() for name, text in code.files.items()}


def _build(folder) -> None:
    from mesocircuit.codegen.build import require_compiler

    require_compiler()
    folder = Path(folder)
    if (folder / OUTFB_BINARY).exists():
        return
    proc = subprocess.run(["make", "-s", "-j2", "-C", str(folder), OUTFB_BINARY], capture_output=True, text=True)
    if proc.returncode != 0:
        raise MesocircuitError(f"building the generated code in {folder} failed:\n{proc.stderr.strip()[-4000:]}")


def run_outfb_binary(folder, source: str, index: int, steps: int, n_states: int, n_inputs: int):
    """Build (make, once) and run the harness on one impulse; returns (x, u) arrays (steps x n, steps x m)."""
    _build(folder)
    folder = Path(folder)
    done = subprocess.run([str(folder / OUTFB_BINARY), source, str(index), str(steps)], capture_output=True, text=True)
    if done.returncode != 0:
        raise MesocircuitError(f"{folder / OUTFB_BINARY} {source} {index} {steps} failed (exit {done.returncode}): "
                               f"{done.stderr.strip()}")
    out = np.array([[float(v) for v in line.split()] for line in done.stdout.splitlines()]).reshape(steps, -1)
    return out[:, :n_states], out[:, n_states:n_states + n_inputs]


def outfb_float32_error(folder, graph, steps: int | None = None) -> dict:
    """Largest |harness - executed| over x and u, t < steps (default T + 1), on impulses in w (states spread as
    state feedback's, at most codegen.build.FLOAT32_IMPULSES) and in v (sensors, likewise), the executed run being
    the vectorized executor in double (analysis/outfb.run_outfb); with the peak |x|, |u| it is relative to."""
    from mesocircuit.analysis.outfb import run_outfb
    from mesocircuit.codegen.build import impulse_states
    from mesocircuit.realizations.output_feedback import measurement_of_graph

    n, m = graph.n_states, graph.n_inputs
    p = measurement_of_graph(graph)[0].shape[0]
    steps = int(graph.provenance.horizon) + 1 if steps is None else int(steps)
    states, sensors = impulse_states(n), impulse_states(p) if p else np.zeros(0, dtype=np.int64)
    cols = states.size + sensors.size
    W0 = np.zeros((n, cols))
    W0[states, np.arange(states.size)] = 1.0
    V0 = np.zeros((p, cols))
    V0[sensors, states.size + np.arange(sensors.size)] = 1.0
    want_x, want_u = np.zeros((steps, n, cols)), np.zeros((steps, m, cols))
    for k, x, u in run_outfb(graph, lambda t: W0 if t == 0 else 0.0, lambda t: V0 if t == 0 else 0.0, steps, cols):
        want_x[k], want_u[k] = x, u
    err, peak = 0.0, float(max(np.abs(want_x).max(initial=0.0), np.abs(want_u).max(initial=0.0)))
    for c, (source, j) in enumerate([("w", int(j)) for j in states] + [("v", int(q)) for q in sensors]):
        x, u = run_outfb_binary(folder, source, j, steps, n, m)
        err = max(err, float(np.abs(x - want_x[:, :, c]).max(initial=0.0)),
                  float(np.abs(u - want_u[:, :, c]).max(initial=0.0)))
    return {"max_error": err, "peak": peak, "relative_error": err / peak if peak else 0.0, "impulses": int(cols),
            "steps": steps, "states": states.tolist() if states.size < n else "all",
            "sensors": sensors.tolist() if sensors.size < p else "all"}


def _register() -> None:
    from mesocircuit.core.methods import Realization
    from mesocircuit.realizations.base import register_hook

    register_hook(Realization.OUTPUT_FEEDBACK, "codegen.generate", _generate)
    register_hook(Realization.OUTPUT_FEEDBACK, "codegen.codegen", codegen_outfb)


_register()
