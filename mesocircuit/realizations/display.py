"""How a CompiledController and a HealthReport show themselves without the layers above it: its one-line repr and the plain
table its _repr_html_ falls back to when no presenter is registered (the application registers the
interactive viewer: core/presenters.py)."""

from __future__ import annotations

from mesocircuit.core.display import html_table, one_line, short_number

__all__ = ["compiled_repr", "compiled_table", "health_repr", "health_html"]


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


def health_repr(health) -> str:
    """A HealthReport in one line: method, spectral radius, verdict, truncation residual."""
    stable = {True: "internally stable", False: "UNSTABLE", None: None}[health.stable]
    return one_line("HealthReport", [
        health.method, f"spectral radius {short_number(health.spectral_radius)}", stable,
        None if health.residual_norm is None else f"|Delta| {short_number(health.residual_norm, '.2e')}"])


def health_html(health) -> str:
    """A HealthReport as a notebook table: radius, bracket, verdict, how it was decided, residual, warning."""
    stable = {True: "internally stable", False: "UNSTABLE", None: "undecided"}[health.stable]
    rows = [("method", health.method or "n/a"), ("spectral radius", short_number(health.spectral_radius)),
            ("bracket", f"[{short_number(health.bounds[0])}, {short_number(health.bounds[1])}]"
             if health.bounds else "n/a"),
            ("verdict", stable), ("exact", health.exact), ("how", health.note)]
    if health.residual_norm is not None:
        rows.append((f"||Delta_T|| ({health.residual_norm_kind})", short_number(health.residual_norm, ".2e")))
    warning = getattr(health, "warning", None)
    if warning:
        rows.append(("warning", warning))
    return html_table("HealthReport: the implemented closed loop", rows)
