"""C99 for the output-feedback controller (conventions section 9; realizations/output_feedback.py): the gains the
compiled graph holds, read back through the realization, one step of every node's controller in two phases, and
a closed-loop harness whose plant takes the process noise w and the measurement noise v, so that impulses in w
reproduce R, M and impulses in v reproduce N, L.

Phase 1 (every node): beta_i(t) = - sum R(k)[i, j] beta_j(t+1-k) - sum N(k)[i, q] y_q(t-k), reading lags >= 1
only (R from k = 2, N from k = 1), so no node waits for another's phase 1. Phase 2 (every node):
u_p(t) = sum M(k)[p, j] beta_j(t+1-k) + sum L(k)[p, q] y_q(t-k), which reads this step's beta_j (M(1)) and
y_q (L(0)) from phase 1 and the sensors. Histories are ring buffers of depth T + 1 over beta and y. (A sensing
delay s is in the gains' support, M(k) = 0 for k <= s and L(k) = 0 for k < s: the C runs beta in real time.)

The choices are state feedback's (ccode/api.py), with the same meaning:
  variant   "per-node": one file outfb_node_<i>.c per network node with its two phases as straight-line code;
            "table": one generic loop over per-node gain tables; "auto": per-node up to PER_NODE_LIMIT nodes.
            Both sum every gain in the same order, so they print identical bytes.
  float32   the controller's gains, histories and sums are float (the plant, w, v and the printout stay
            double). A gain below the smallest normal float is written as 0 and counted (`float32_flushed`),
            one beyond the largest float is refused naming it; `codegen` builds and runs the harness on
            impulses in w and in v first and reports the single-precision error against the double-precision
            execution of the graph (`float32`).

The tables come from ccode/outfb_tables.py, the C text from ccode/outfb_emit.py, the harness runs from
ccode/outfb_run.py; `mesocircuit.ccode.api.generate` / `codegen` (the one entry) reach this generator through
the realization's "codegen.generate" hook.

Files: outfb_controller.h / .c (histories and `outfb_step`; the table variant's tables), outfb_nodes.h and
outfb_node_<i>.c (per-node variant), outfb_loop.c (harness: `outfb_loop w J STEPS`, `outfb_loop v Q STEPS` for
unit impulses w(0) = e_J / v(0) = e_Q, `outfb_loop --stdin STEPS` reading n values of w then p values of v per
step; prints x(t) then u(t) per line, t = 0..STEPS-1), Makefile, resources.json (variant, number type, gains,
and the float32 facts).
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

from mesocircuit.ccode.api import choose_variant, codegen
from mesocircuit.ccode.cfmt import Real
from mesocircuit.ccode.outfb_emit import OUTFB_BINARY, emit_outfb
from mesocircuit.ccode.outfb_run import outfb_float32_error
from mesocircuit.ccode.outfb_tables import fit_outfb_float32, outfb_tables
from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Realization
from mesocircuit.realizations.base import register_hook

__all__ = ["generate_outfb", "write_outfb", "GeneratedOutfb"]


def _graph_of(compiled):
    from mesocircuit.graph.ir import SignalGraph
    from mesocircuit.realizations.compile import CompiledController

    graph = compiled.graph if isinstance(compiled, CompiledController) else compiled
    if not isinstance(graph, SignalGraph):
        raise InputError(f"output-feedback codegen needs a CompiledController (compile_maps) or its "
                         f"SignalGraph, got {type(compiled).__name__}")
    return graph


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
        """resources.json's content."""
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
        from mesocircuit.ccode.resources import float32_lines

        lines += float32_lines(self.float32_flushed, self.float32, inputs=" (w and v)")
        return "\n".join(lines)

    def summary_for(self, shown: str | None = None) -> str:
        """What `mesocircuit codegen` prints: the summary and how to build and run the w/v harness."""
        folder = shown if shown is not None else self.out_dir
        return "\n".join([self.summary(shown), f"  build: make -C {folder}   run: {folder}/{OUTFB_BINARY} w J STEPS | "
                                              f"v Q STEPS | --stdin STEPS (n values of w, then p of v, per step)"])

    def measure_float32(self, graph, horizon: int | None = None) -> "GeneratedOutfb":
        """These files with the single-precision error measured: built and run in a scratch folder on impulses
        in w and in v over `horizon` steps (default T + 1; needs cc and make), into resources.json."""
        with tempfile.TemporaryDirectory(prefix="mesocircuit-outfb-") as tmp:
            for name, text in self.files.items():
                (Path(tmp) / name).write_text(text)
            return _with_report(replace(self, float32=outfb_float32_error(tmp, graph, horizon)))

    def written_to(self, out_dir: Path) -> "GeneratedOutfb":
        """The same, recording the folder it was written to."""
        return replace(self, out_dir=out_dir)


def _generate(compiled, variant: str, float32: bool) -> GeneratedOutfb:
    graph = _graph_of(compiled)
    t = outfb_tables(graph)
    chosen = choose_variant(variant, t["n_nodes"])
    real = Real(float32)
    flushed = None
    if real.float32:
        t, flushed = fit_outfb_float32(t)
    files = emit_outfb(t, real, chosen, graph.plant, int(graph.provenance.horizon))
    code = GeneratedOutfb(files=files, variant=chosen, real="float32" if real.float32 else "double",
                          gains=int(t["value"].size), nodes=t["n_nodes"],
                          float32_flushed=None if flushed is None else flushed.to_dict())
    return _with_report(code)


def _with_report(code: GeneratedOutfb) -> GeneratedOutfb:
    return replace(code, files={**code.files, "resources.json": json.dumps(code.report(), indent=1, sort_keys=True)
                                + "\n"})


def generate_outfb(compiled, variant: str = "auto", float32: bool = False) -> dict:
    """{file name: text} of the output-feedback controller and its closed-loop harness (`variant` and `float32` as
    for state feedback; module docstring), in memory; no float32 error is measured here (`codegen` does)."""
    return _generate(compiled, variant, float32).files


def write_outfb(compiled, out_dir, variant: str = "auto", float32: bool = False) -> dict:
    """Write the files into out_dir as one unit (codegen.api.codegen); returns {path: bytes}."""
    code = codegen(compiled, out_dir, variant=variant, float32=float32)
    return {code.out_dir / name: text.encode() for name, text in code.files.items()}


register_hook(Realization.OUTPUT_FEEDBACK, "codegen.generate", _generate)
