"""The backend's entry points: `generate` (compiled graph -> C sources and the resource report, in
memory) and `codegen` (the same, written into a folder; with --float32 it first builds and runs the
harness in a scratch folder to measure what single precision costs). Nothing is written when any step
fails."""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

from mesocircuit.ccode.cfmt import Real
from mesocircuit.ccode.emit_harness import emit_harness
from mesocircuit.ccode.emit_nodes import emit_per_node
from mesocircuit.ccode.emit_table import emit_table
from mesocircuit.ccode.program import NodePrograms, build_programs
from mesocircuit.ccode.resources import ResourceReport, format_resources, resource_report
from mesocircuit.core.errors import InputError
from mesocircuit.realizations.base import hook_for

__all__ = ["GeneratedCode", "generate", "codegen", "choose_variant", "check_out_dir", "VARIANTS", "PER_NODE_LIMIT"]

VARIANTS = ("auto", "per-node", "table")
PER_NODE_LIMIT = 256   # 'auto' writes one file per node up to this many nodes, tables beyond


@dataclass(frozen=True, eq=False)
class GeneratedCode:
    """The generated files ({name: text}), the report, and where they were written (if they were)."""

    files: dict
    resources: ResourceReport
    programs: NodePrograms
    variant: str
    out_dir: Path | None = None
    seconds: float = 0.0

    def summary(self) -> str:
        where = f" in {self.out_dir}" if self.out_dir else ""
        head = (f"generated C99 ({self.variant} variant, {self.resources.real}): {len(self.files)} files{where}, "
                f"{self.programs.n_nodes} nodes, {self.seconds:.2f} s")
        run = self.out_dir or Path("DIR")
        return "\n".join([head, format_resources(self.resources),
                          f"  build: make -C {run}   run: {run}/closed_loop STATE STEPS  |  "
                          f"{run}/closed_loop --stdin STEPS < disturbances.txt"])

    def summary_for(self, shown: str | None = None) -> str:
        """What `mesocircuit codegen` prints (`shown`: the folder as the user named it; this one prints its own)."""
        return self.summary()

    def measure_float32(self, graph, horizon: int | None = None) -> "GeneratedCode":
        """These files with the single-precision realization error measured: the harness built and run in a
        scratch folder on impulses over `horizon` steps (default T + 1; needs cc and make), into resources.json."""
        from mesocircuit.ccode.build import float32_error, make, require_compiler

        require_compiler()
        steps = int(horizon if horizon is not None else (self.programs.facts.horizon or 20) + 1)
        with tempfile.TemporaryDirectory(prefix="mesocircuit-codegen-") as tmp:
            for name, text in self.files.items():
                (Path(tmp) / name).write_text(text)
            make(tmp)
            measured = float32_error(tmp, graph, steps)
        report = replace(self.resources, float32=measured)
        return replace(self, files={**self.files, "resources.json": _report_text(report)}, resources=report)

    def written_to(self, out_dir: Path) -> "GeneratedCode":
        """The same, recording the folder it was written to."""
        return replace(self, out_dir=out_dir)


def choose_variant(variant: str, n_nodes: int) -> str:
    if variant not in VARIANTS:
        raise InputError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    if variant == "auto":
        return "per-node" if n_nodes <= PER_NODE_LIMIT else "table"
    return variant


def _graph_of(compiled):
    from mesocircuit.realizations.compile import CompiledController
    from mesocircuit.graph.ir import SignalGraph

    if isinstance(compiled, CompiledController):
        return compiled.graph
    if isinstance(compiled, SignalGraph):
        return compiled
    raise TypeError(f"codegen needs a CompiledController (from compile_maps) or its SignalGraph, got "
                     f"{type(compiled).__name__}")


def generate(compiled, variant: str = "auto", float32: bool = False) -> GeneratedCode:
    """C sources for every node, the harness, the Makefile and resources.json, in memory (a realization with its
    own generator answers through its "codegen.generate" hook, realizations/base.hook_for)."""
    start = time.perf_counter()
    graph = _graph_of(compiled)
    own = hook_for(graph, "codegen.generate")
    if own is not None:
        return own(compiled, variant, float32)
    prog = build_programs(graph)
    chosen = choose_variant(variant, prog.n_nodes)
    real = Real(float32)
    flushed = None
    if real.float32:  # every coefficient a normal float: tiny ones become 0 (reported), huge ones are refused
        from mesocircuit.ccode.precision import fit_float32

        prog, flushed = fit_float32(prog, graph)
    if chosen == "per-node":
        files = emit_per_node(prog, graph, real)
        node_sources = [f"node_{i}.c" for i in range(prog.n_nodes)] + ["nodes_dispatch.c"]
    else:
        files = emit_table(prog, real)
        node_sources = ["node_offsets.c", "node_ops.c", "node_coefs.c", "node_generic.c"]
    files.update(emit_harness(prog, real, node_sources))
    report = resource_report(prog, graph, chosen, real)
    if flushed is not None:
        report = replace(report, float32_flushed=flushed.to_dict())
    files["resources.json"] = _report_text(report)
    return GeneratedCode(files=files, resources=report, programs=prog, variant=chosen,
                         seconds=time.perf_counter() - start)


def _report_text(report: ResourceReport) -> str:
    return json.dumps(report.to_dict(), indent=1, sort_keys=True) + "\n"


def check_out_dir(out_dir) -> Path:
    """`out_dir` as a Path, once it can be the folder generated code goes to (a folder, or a name whose parent
    folder exists).

    Raises
    ------
    InputError
        No name, a file of that name, or a missing parent folder (the message says which).
    """
    if out_dir is None or str(out_dir) == "" or "\x00" in str(out_dir):
        raise InputError(f"--out {out_dir!r}: give the folder the generated code goes to")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: it is a file, not a folder; give a folder name (it is created if missing)")
    parent = out.parent if str(out.parent) else Path(".")
    if not out.exists() and not parent.is_dir():
        raise InputError(f"--out {out}: its parent folder {parent} does not exist; create it first")
    return out


def codegen(compiled, out_dir, variant: str = "auto", float32: bool = False, horizon: int | None = None,
            ) -> GeneratedCode:
    """Generate the C code of a compiled controller and write it into a folder.

    One C file per node ("per-node") or one table-driven program ("table"), the closed-loop
    harness with the plant, a Makefile and resources.json (the resources per node and in total). The folder is
    created if missing; the files appear together or not at all. With `float32` the harness is
    built and run on impulses first (needs ``cc`` and ``make``) and the single-precision realization
    error goes into the report.

    Parameters
    ----------
    compiled : CompiledController or SignalGraph
        The controller to generate.
    out_dir : str or pathlib.Path
        The folder to write (created if missing; its parent must exist).
    variant : {"auto", "per-node", "table"}, default "auto"
        The code layout ("auto" chooses by size).
    float32 : bool, default False
        Generate single-precision code, and measure its realization error.
    horizon : int, optional
        The steps of the float32 measurement (default: the graph's T + 1).

    Returns
    -------
    GeneratedCode
        ``files`` (name -> text), ``resources``, ``variant``, ``out_dir``, ``seconds`` and
        ``summary()``.

    Raises
    ------
    TypeError
        `compiled` is neither a CompiledController nor a SignalGraph.
    InputError
        An `out_dir` that is a file or whose parent does not exist, or an unknown variant.
    MesocircuitError
        With `float32`: no C compiler or make, or the harness fails.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import mesocircuit as mc
    >>> compiled = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml"))).compiled
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     code = mc.codegen(compiled, pathlib.Path(folder) / "c")
    ...     written = sorted(p.name for p in (pathlib.Path(folder) / "c").iterdir())
    >>> code.variant, "node_3.c" in written, "Makefile" in written
    ('per-node', True, True)
    """
    graph = _graph_of(compiled)
    out = check_out_dir(out_dir)
    code = generate(compiled, variant=variant, float32=float32)   # a realization's own generator: its hook
    if float32:
        code = code.measure_float32(graph, horizon)
    from mesocircuit.io.atomic import atomic_write_all

    try:
        out.mkdir(exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create the folder: {exc.strerror or exc}") from None
    atomic_write_all({out / name: text.encode() for name, text in code.files.items()})
    return code.written_to(out)
