"""A compiled controller in a notebook: the interactive viewer in an iframe, with the costs its maps
know. `import mesocircuit` registers `compiled_html` as CompiledController._repr_html_'s presenter
(core/presenters.py)."""

from __future__ import annotations

import html

from mesocircuit.analysis.maps_cost import maps_cost
from mesocircuit.analysis.report import analyze
from mesocircuit.realizations.base import hook_for
from mesocircuit.viewer import html_for_graph, notebook_iframe

__all__ = ["compiled_html"]


def compiled_html(compiled, height: int = 760) -> str:
    """A compiled controller in a notebook: the viewer (in an iframe) with the costs its maps know
    (H2, LQR, normalized) in the summary, beside the analysis of its graph; a realization with its
    own passes (output feedback) shows its own page."""
    if hook_for(compiled.graph, "analysis.report_dict") is not None:   # its own passes (viewer.to_html asks them)
        return notebook_iframe(compiled, height)
    analysis = analyze(compiled.graph, maps=compiled.maps, realization_check=False)
    report = analysis.to_dict()
    report["cost"] = maps_cost(compiled.maps)
    page = html_for_graph(compiled.graph, report, str(compiled.maps.plant.name), analysis=analysis)
    return (f'<iframe srcdoc="{html.escape(page, quote=True)}" style="width: 100%; height: {int(height)}px; '
            f'border: 1px solid #ddd" sandbox="allow-scripts"></iframe>')
