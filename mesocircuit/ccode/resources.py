"""The per-node resource report of the generated controllers: bytes of state (delay cells, link
buffers, the ring buffers' 16-bit heads), bytes of coefficients, multiply-adds and adds per step, messages sent and
received per step; checked against the memory pass (analysis/memory.py) before it is returned."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mesocircuit.analysis.memory import memory
from mesocircuit.ccode.cfmt import Real
from mesocircuit.ccode.emit_table import table_bytes_per_node
from mesocircuit.ccode.program import NONE, CodegenError, NodePrograms
from mesocircuit.graph.ir import SignalGraph

__all__ = ["ResourceReport", "resource_report", "format_resources"]

PRINT_NODES = 16   # the printed report lists every node up to this many, else a summary


@dataclass(frozen=True, eq=False)
class ResourceReport:
    """Per-node arrays (index = node) plus the variant and number type they were counted for."""

    variant: str
    real: str
    real_bytes: int
    delay_cells: np.ndarray
    cell_bytes: np.ndarray
    link_buffer_cells: np.ndarray    # messages in flight on the links this node reads
    link_buffer_bytes: np.ndarray
    head_bytes: np.ndarray
    state_bytes: np.ndarray          # cell_bytes + link_buffer_bytes + head_bytes
    coefficient_bytes: np.ndarray
    table_bytes: np.ndarray          # const index/offset tables (table-driven variant; 0 per-node)
    multiply_adds: np.ndarray
    adds: np.ndarray
    messages_sent: np.ndarray
    messages_received: np.ndarray
    float32: dict | None = field(default=None)
    # --float32: coefficients below the smallest normal float written as 0 (precision.Flushed.to_dict)
    float32_flushed: dict | None = field(default=None)

    @property
    def n_nodes(self) -> int:
        return int(self.delay_cells.size)

    def to_dict(self) -> dict:
        keys = ("delay_cells", "cell_bytes", "link_buffer_cells", "link_buffer_bytes", "head_bytes", "state_bytes",
                "coefficient_bytes", "table_bytes", "multiply_adds", "adds", "messages_sent", "messages_received")
        nodes = [{"node": i, **{k: int(getattr(self, k)[i]) for k in keys}} for i in range(self.n_nodes)]
        return {"schema": "mesocircuit.codegen/1", "variant": self.variant, "real": self.real,
                "real_bytes": self.real_bytes, "nodes": nodes,
                "totals": {k: int(getattr(self, k).sum()) for k in keys}, "float32": self.float32,
                "float32_flushed": self.float32_flushed}


def _per_node_count(mask: np.ndarray, owner_node: np.ndarray, N: int) -> np.ndarray:
    return np.bincount(owner_node[mask], minlength=N).astype(np.int64)


def resource_report(prog: NodePrograms, graph: SignalGraph, variant: str, real: Real) -> ResourceReport:
    N = prog.n_nodes
    rb = real.nbytes
    line_node = np.repeat(np.arange(N), np.diff(prog.line_off))
    cells = np.bincount(line_node, weights=prog.line_len, minlength=N).astype(np.int64)
    in_node = np.repeat(np.arange(N), np.diff(prog.in_off))
    link_cells = np.bincount(in_node, weights=prog.in_latency, minlength=N).astype(np.int64)
    _check_memory_pass(graph, cells, prog, N)
    head = 2 * np.diff(prog.line_off).astype(np.int64)     # one 16-bit write position per ring buffer
    # multiply-adds: every term whose coefficient is not +-1 (a +-1 is an add or a subtract)
    sum_node = np.repeat(np.arange(N), np.diff(prog.sum_off))
    term_node = np.repeat(sum_node, np.diff(prog.term_off))
    out_node = np.repeat(np.arange(N), np.diff(prog.out_off))
    act_node = np.repeat(np.arange(N), np.diff(prog.u_off))
    macs = np.zeros(N, dtype=np.int64)
    for t, owner in ((prog.terms, term_node), (prog.out, out_node), (prog.act, act_node), (prog.write, line_node)):
        macs += _per_node_count((np.abs(t.coef) != 1.0) & (t.kind != NONE), owner, N)
    terms_per_sum = np.diff(prog.term_off)
    adds = np.bincount(sum_node, weights=np.maximum(terms_per_sum - 1, 0), minlength=N).astype(np.int64)
    sent = np.bincount(out_node, weights=prog.out_links, minlength=N).astype(np.int64)
    received = np.diff(prog.in_off).astype(np.int64)
    table = table_bytes_per_node(prog, real) if variant == "table" else np.zeros(N, dtype=np.int64)
    return ResourceReport(
        variant=variant, real=real.c_type, real_bytes=rb, delay_cells=cells, cell_bytes=cells * rb,
        link_buffer_cells=link_cells, link_buffer_bytes=link_cells * rb, head_bytes=head,
        state_bytes=cells * rb + link_cells * rb + head, coefficient_bytes=macs * rb,
        table_bytes=np.asarray(table, dtype=np.int64), multiply_adds=macs, adds=adds, messages_sent=sent,
        messages_received=received)


def _check_memory_pass(graph: SignalGraph, cells: np.ndarray, prog: NodePrograms, N: int) -> None:
    """The generated storage must be exactly the memory pass's cells and link delay elements."""
    mem = memory(graph)
    want = np.zeros(N, dtype=np.int64)
    want[:mem.cells_per_node.size] = mem.cells_per_node
    if not np.array_equal(want, cells):
        i = int(np.flatnonzero(want != cells)[0])
        raise CodegenError(f"node {i} would get {int(cells[i])} delay cells but the memory pass counts "
                           f"{int(want[i])}; this is a bug in the C backend")
    by_reader = np.bincount(mem.link_reader, weights=mem.link_latency, minlength=N).astype(np.int64)
    # a retimed link (program.py: a latency-0 link sending a cell) holds one element the graph keeps in the cell
    held = prog.in_latency - (0 if prog.in_retimed is None else prog.in_retimed.astype(np.int64))
    held = held - (0 if prog.in_composed is None else prog.in_composed)   # a sensing delay read through a link
    mine = np.bincount(np.repeat(np.arange(N), np.diff(prog.in_off)), weights=held,
                       minlength=N).astype(np.int64)
    if not np.array_equal(by_reader[:N], mine):
        raise CodegenError("the link buffers disagree with the memory pass's link delay elements; this is a bug "
                           "in the C backend")


def format_resources(rep: ResourceReport) -> str:
    lines = [f"resources per node ({rep.variant} variant, {rep.real}; bytes unless said otherwise):",
             f"  {'node':>6} {'cells':>7} {'state':>8} {'(links)':>8} {'coeffs':>8} {'MACs':>7} {'adds':>6} "
             f"{'sent':>5} {'recv':>5}"]
    N = rep.n_nodes
    rows = range(N) if N <= PRINT_NODES else ()
    for i in rows:
        lines.append(f"  {i:>6} {rep.delay_cells[i]:>7} {rep.state_bytes[i]:>8} {rep.link_buffer_bytes[i]:>8} "
                     f"{rep.coefficient_bytes[i]:>8} {rep.multiply_adds[i]:>7} {rep.adds[i]:>6} "
                     f"{rep.messages_sent[i]:>5} {rep.messages_received[i]:>5}")
    if N > PRINT_NODES:
        for label, fn in (("min", np.min), ("median", np.median), ("max", np.max)):
            vals = [fn(getattr(rep, k)) for k in ("delay_cells", "state_bytes", "link_buffer_bytes",
                                                  "coefficient_bytes", "multiply_adds", "adds", "messages_sent",
                                                  "messages_received")]
            lines.append(f"  {label:>6} " + " ".join(f"{v:>{w}g}" for v, w in zip(vals, (7, 8, 8, 8, 7, 6, 5, 5))))
    tot = {k: int(getattr(rep, k).sum()) for k in ("delay_cells", "state_bytes", "link_buffer_bytes",
                                                   "coefficient_bytes", "multiply_adds", "adds", "messages_sent",
                                                   "messages_received", "table_bytes")}
    lines.append(f"  {'total':>6} {tot['delay_cells']:>7} {tot['state_bytes']:>8} {tot['link_buffer_bytes']:>8} "
                 f"{tot['coefficient_bytes']:>8} {tot['multiply_adds']:>7} {tot['adds']:>6} "
                 f"{tot['messages_sent']:>5} {tot['messages_received']:>5}")
    lines.append(f"  state = {rep.real_bytes}-byte delay cells + link buffers (messages in flight) + 2-byte line heads; "
                 f"cells agree with the memory pass")
    if tot["table_bytes"]:
        lines.append(f"  const index tables: {tot['table_bytes']:,} bytes in all")
    lines += float32_lines(rep.float32_flushed, rep.float32)
    return "\n".join(lines)


def float32_lines(flushed: dict | None, error: dict | None, inputs: str = "") -> list[str]:
    """The summary lines of a --float32 build: the coefficients flushed to 0 (`flushed`) and the error the
    harness measured against double precision (`error`); `inputs`, e.g. " (w and v)", names what drove it."""
    lines = []
    if flushed:
        f = flushed
        where = ", ".join(map(str, f["nodes"][:8])) + (", ..." if len(f["nodes"]) > 8 else "")
        lines.append(f"  float32: {f['count']} coefficient(s) below the smallest normal float {f['below']:.3g} "
                     f"(largest {f['largest_magnitude']:.3g}) written as 0, at node(s) {where}")
    if error:
        f = error
        lines.append(f"  float32 realization error: {f['max_error']:.3e} ({f['relative_error']:.3e} of the peak "
                     f"{f['peak']:.3g}), measured by the harness on {f['impulses']} impulse(s) x {f['steps']} "
                     f"steps{inputs}")
    return lines
