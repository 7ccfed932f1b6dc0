"""Interactive viewer: one self-contained, offline HTML file per compiled controller (network, report
summary, and per node its circuit, memory patch, equations and counts), drawn with cytoscape.js."""

from __future__ import annotations

from mesocircuit.viewer.data import page_data
from mesocircuit.viewer.page import render_page
from mesocircuit.viewer import iop, outfb  # noqa: F401 - register their circuits' page hooks

__all__ = ["to_html", "html_for_graph", "notebook_iframe", "page_data", "render_page"]


def html_for_graph(graph, report: dict, title: str, analysis=None) -> str:
    """The page for a graph IR and its report dict (the CLI's JSON report, or analysis.to_dict());
    `analysis` (the analysis of this graph: an AnalysisReport, or output feedback's OutfbAnalysis) saves
    recomputing its classification and memory."""
    cls = analysis.classification if analysis is not None else None
    mem = analysis.memory if analysis is not None else None
    return render_page(page_data(graph, report, title, classification=cls, mem=mem))


def to_html(compiled, report: dict | None = None, title: str | None = None) -> str:
    """The interactive viewer page of a compiled controller, as one self-contained HTML string.

    Without `report` the graph is analysed here (with the compiled controller's maps, for the
    allowed counts); the costs, the realization check and the health come from `run`: pass
    ``result.report`` to show them.

    Parameters
    ----------
    compiled : CompiledController or SignalGraph
        From `compile_maps`, `compile_spec` or ``run(spec).compiled``.
    report : dict, optional
        The JSON report to show (``Result.report``).
    title : str, optional
        The page title (default: the plant's name and method).

    Returns
    -------
    str
        The HTML page.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> result = mc.run(mc.example_path("paper_ring.toml"))
    >>> page = mc.to_html(result.compiled, report=result.report)
    >>> page.startswith("<!DOCTYPE html>"), len(page) > 1000
    (True, True)
    """
    from mesocircuit.analysis import analyze

    graph = getattr(compiled, "graph", compiled)
    analysis = None
    from mesocircuit.realizations.base import hook_for

    own = hook_for(graph, "analysis.report_dict" if hasattr(compiled, "maps") else "analysis.graph_report_dict")
    if report is None and own is not None:   # a realization with its own passes (its registered hook)
        report = own(compiled if hasattr(compiled, "maps") else graph)
    if report is None:
        analysis = analyze(graph, maps=getattr(compiled, "maps", None), realization_check=False)
        report = analysis.to_dict()
        maps = getattr(compiled, "maps", None)
        if maps is not None and "cost" not in report:  # the costs the maps know by themselves
            from mesocircuit.analysis.maps_cost import maps_cost

            report["cost"] = maps_cost(maps)
    if title is None:
        title = str(report.get("plant", {}).get("name") or f"{graph.n_nodes}-node controller")
    return html_for_graph(graph, report, title, analysis=analysis)


def notebook_iframe(compiled, height: int = 760) -> str:
    """The viewer inside an <iframe srcdoc=...> (its script and ids stay apart from the notebook's);
    what a compiled controller shows as HTML in a notebook."""
    import html

    page = to_html(compiled)
    return (f'<iframe srcdoc="{html.escape(page, quote=True)}" style="width: 100%; height: {int(height)}px; '
            f'border: 1px solid #ddd" sandbox="allow-scripts"></iframe>')
