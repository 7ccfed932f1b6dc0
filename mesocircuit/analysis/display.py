"""How the analysis layer's reports show themselves: the one-line reprs of AnalysisReport and
HealthReport, their HTML tables, and the analysis rows a Result's table shares (the classes'
__repr__ and _repr_html_ call these)."""

from __future__ import annotations

from mesocircuit.core.display import html_table, one_line, short_nodes, short_number

__all__ = ["analysis_repr", "analysis_html", "analysis_rows", "health_repr", "health_html"]


def _pathway_text(pathways) -> str:
    r = pathways.realized
    return f"forward {r['forward']}, predictive IFP {r['predictive_ifp']}, communicative IFP {r['communicative_ifp']}"


def analysis_repr(report) -> str:
    """An AnalysisReport in one line: realized pathways, memory, causality, realization error."""
    real = report.realization
    return one_line("AnalysisReport", [
        report.method, _pathway_text(report.pathways) + " (realized)", f"memory {report.memory.total}",
        "causal" if report.causality.ok else f"causality VIOLATED ({len(report.causality.violations)})",
        None if real is None else f"realization error {short_number(real.max_error, '.1e')}"])


def analysis_rows(data: dict) -> list:
    """The table rows (pathways, memory, causality, realization) of an analysis' JSON report dict
    (AnalysisReport.to_dict(), or the "pathways" ... "realization" entries of run()'s report)."""
    pw = data["pathways"]
    rows = [("pathways (allowed / realized)",)]
    for key, label in (("forward", "forward"), ("predictive_ifp", "predictive IFP"),
                       ("communicative_ifp", "communicative IFP")):
        allowed = "n/a" if pw["allowed"] is None else pw["allowed"][key]
        rows.append((label, f"{allowed} / {pw['realized'][key]}"))
    ratio = pw["ratio"]
    rows.append(("IFP / forward",
                 f"{short_number(ratio.get('allowed'), '.3g')} / {short_number(ratio.get('realized'), '.3g')}"))
    mem = data["memory"]
    rows += [("memory",), ("total elements", mem["total"]), ("cells at nodes", mem["cells_total"]),
             ("in links", mem["link_elements"]), ("per node", short_nodes(mem["per_node"], 16))]
    cz = data["causality"]
    rows += [("causality",), ("ok", cz["ok"])]
    rows += [("violation", v) for v in cz["violations"][:10]]
    re_ = data["realization"]
    rows += [("realization",), ("max error", short_number(re_["max_error"], ".1e")), ("steps", re_["steps"])]
    return rows


def analysis_html(report) -> str:
    """An AnalysisReport as a notebook table (analysis_rows of its to_dict())."""
    return html_table(f"mesocircuit analysis ({report.method})", analysis_rows(report.to_dict()))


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
