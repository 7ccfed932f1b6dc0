"""How a CompiledController shows itself without the layers above it: its one-line repr and the plain
table its _repr_html_ falls back to when no presenter is registered (the application registers the
interactive viewer: core/presenters.py)."""

from __future__ import annotations

from mesocircuit.core.display import html_table, one_line, short_number

__all__ = ["compiled_repr", "compiled_table"]


def compiled_repr(compiled) -> str:
    """A CompiledController in one line: method, sizes, the gains the tolerance kept, the realization error."""
    graph = compiled.graph
    return one_line("CompiledController", [
        str(graph.method or "?"), f"{graph.n_nodes} nodes", f"{graph.n_blocks} blocks",
        f"{graph.n_edges} edges", f"gains kept {compiled.gains_kept}, dropped {compiled.gains_dropped} at tol "
        f"{compiled.tol:g}", f"realization error {short_number(compiled.realization_error, '.1e')}"])


def compiled_table(compiled) -> str:
    """A CompiledController as a plain notebook table (the figures of its one-line repr)."""
    graph = compiled.graph
    rows = [("method / realization", f"{graph.method or '?'} / {compiled.realization}"),
            ("nodes / blocks / edges", f"{graph.n_nodes} / {graph.n_blocks} / {graph.n_edges}"),
            ("gains kept / dropped", f"{compiled.gains_kept} / {compiled.gains_dropped}"),
            ("compile tolerance", f"{compiled.tol:g}"),
            ("realization error", short_number(compiled.realization_error, ".1e"))]
    return html_table("CompiledController", rows)
