"""How the analysis layer's reports show themselves: the one-line repr of AnalysisReport, its HTML
table, and the analysis rows a Result's table shares (the class's __repr__ and _repr_html_ call these;
HealthReport's are in realizations/display.py, beside its class)."""

from __future__ import annotations

from mesocircuit.core.display import html_table, one_line, short_nodes, short_number

__all__ = ["analysis_repr", "analysis_html", "analysis_rows"]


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
