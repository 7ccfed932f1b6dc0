"""The self-contained HTML page: the summary table (written here, readable without scripts), the
embedded page data, and the inlined assets (cytoscape.js, the viewer's script and style sheet).
Nothing is fetched from another host; the same inputs give the same bytes."""

from __future__ import annotations

import html
import json
from importlib import resources

from mesocircuit.graph.styles import edge_class_hex
from mesocircuit.core.methods import Method
from mesocircuit.realizations.base import hook_for

__all__ = ["render_page", "number_text", "causality_line", "health_line"]

_ASSETS = resources.files("mesocircuit.viewer") / "assets"
CYTOSCAPE = "cytoscape.js 3.35.1"  # the vendored copy in assets/ (npm package cytoscape)


def _asset(name: str) -> str:
    return (_ASSETS / name).read_text(encoding="utf-8")


def number_text(v, digits: int = 4) -> str:
    """A report number as the summary shows it: n/a for None, yes/no, an int as is, a float to `digits`
    decimals (or in e-notation outside [1e-3, 1e4))."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    return f"{v:.{digits}f}" if 1e-3 <= abs(v) < 1e4 or v == 0 else f"{v:.2e}"


def _summary(data: dict) -> str:
    """The report's headline numbers as static HTML (cost, pathways allowed/realized, memory,
    causality, health); `data`: page_data's summary. A realization whose report reads otherwise answers
    through its "viewer.summary_html" hook."""
    r = data["report"]
    esc = html.escape
    parts = [f"<h1>{esc(data['title'])}</h1>"]
    plant, problem = r.get("plant", {}), r.get("problem", {})
    parts.append(f"<div>{esc(str(plant.get('nodes', data['n_nodes'])))} nodes, "
                 f"{esc(str(plant.get('states', data['n_states'])))} states, "
                 f"{len(data['actuator_node'])} actuators; method {esc(data['method'])}"
                 + (f", T = {problem['horizon']}" if problem.get("horizon") is not None and data["method"] != Method.LQR
                    else "") + "</div>")
    cost = r.get("cost") or {}
    parts.append(f"<div>H2 {number_text(cost.get('h2'))} &middot; LQR {number_text(cost.get('lqr'))} &middot; "
                 f"normalized <b>{number_text(cost.get('normalized'))}</b></div>")
    pw = r.get("pathways", {})
    allowed, realized = pw.get("allowed") or {}, pw.get("realized") or {}
    rows = "".join(f"<tr><th>{label}</th><td>{number_text(allowed.get(key))}</td><td>{number_text(realized.get(key))}</td></tr>"
                   for key, label in (("forward", "forward"), ("predictive_ifp", "predictive IFP"),
                                      ("communicative_ifp", "communicative IFP")))
    parts.append(f"<table><tr><th></th><th>allowed</th><th>realized</th></tr>{rows}</table>")
    mem = r.get("memory", {})
    parts.append(f"<div>memory {number_text(mem.get('total'))} elements ({number_text(mem.get('cells_total'))} cells + "
                 f"{number_text(mem.get('link_elements'))} in links)</div>")
    caus = r.get("causality", {})
    ok = caus.get("ok")
    parts.append(causality_line(ok))
    parts += health_line(r.get("health"))
    return "\n".join(parts)


def causality_line(ok) -> str:
    """The summary's causality line (ok, or VIOLATED in red)."""
    return f"<div>causality <span class=\"{'ok' if ok else 'bad'}\">{'ok' if ok else 'VIOLATED'}</span></div>"


def health_line(health) -> list[str]:
    """The summary's health line (none when the report has no health)."""
    if not health:
        return []
    from mesocircuit.analysis.health import radius_text

    stable = health.get("stable")
    rho = radius_text(health.get("spectral_radius"), health.get("lower"), health.get("upper"),
                      health.get("exact", True))
    warning = health.get("finding") or health.get("warning")
    return ([f"<div>health: spectral radius {html.escape(rho)} "
             f"<span class=\"{'ok' if stable else 'bad'}\">"
             f"{'stable' if stable else ('unstable' if stable is False else 'not computed')}</span></div>"]
            + ([f"<div class=\"bad\">WARNING: {html.escape(warning)}"
                + (f"; {html.escape(health['advice']['text'])}" if health.get("advice") else "") + "</div>"]
               if warning and stable is False else []))


def _legend() -> str:
    """The network's legend (a realization whose links carry otherwise answers through its "viewer.legend" hook)."""
    colour = edge_class_hex()   # the DOT export's and the figures' edge colours (graph/styles.py)
    ifp, plain = colour["communicative_ifp"], colour["forward"]
    return (f'links:<span style="border-top:2px dashed {ifp}"></span>communicative IFP\n'
            f'<span style="border-top:2px solid {plain}"></span>sensed data &middot; nodes: green = actuated &middot; '
            'width = largest gain carried')


# inside <script>, "</script", "<!--" and "<script" all change how the HTML parser reads on (the
# "script data escaped" states), and U+2028/2029 end a line in older JavaScript: every character that
# can matter is written as a JSON \u escape, which JSON.parse reads back to the same string
_SCRIPT_ESCAPES = {ord("<"): "\\u003c", ord(">"): "\\u003e", ord("&"): "\\u0026",
                   0x2028: "\\u2028", 0x2029: "\\u2029"}


def _json_for_script(data: dict) -> str:
    """`data` as JSON safe to embed in a <script type="application/json"> element: no raw <, >, &,
    U+2028 or U+2029 (they appear only as \\u escapes, inside strings, where JSON allows them)."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False).translate(_SCRIPT_ESCAPES)


def render_page(data: dict) -> str:
    """`data` from viewer.data.page_data: {"summary": ..., "detail": ..., "realization": ...} (the summary and
    the legend are the realization's hooks, "viewer.summary_html" and "viewer.legend", where it has them)."""
    title = html.escape(data["summary"]["title"])
    real = data.get("realization")
    summary = _summary if real is None else hook_for(real, "viewer.summary_html", _summary)
    legend = _legend if real is None else hook_for(real, "viewer.legend", _legend)
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="mesocircuit viewer">
<title>{title} — mesocircuit</title>
<style>
html, body {{ margin: 0; padding: 0; }}
{_asset("viewer.css")}
</style>
</head>
<body>
<div id="mesocircuit" data-ready="0">
<header id="mc-summary">
{summary(data["summary"])}
</header>
<main id="mc-net-wrap">
<div id="mc-net"></div>
<div id="mc-tip"></div>
<div id="mc-legend">{legend()}</div>
</main>
<aside id="mc-panel" data-node="" data-memory-cells="">
<form id="mc-jump-form" novalidate><label>jump to node <input id="mc-jump-input" type="number" min="0" max="{data['summary']['n_nodes'] - 1}" step="1"></label>
<button id="mc-jump-go" type="submit">show</button> <span id="mc-jump-msg" class="mc-hint"></span></form>
<div class="mc-hint">Click a node (or a link, for its source) to see its circuit, memory patch and equations; hover a link for its latency and gains. Indices are 0-based.</div>
<h2 id="mc-node-title">no node selected</h2>
<table id="mc-counts"></table>
<h3 class="mc-sec">circuit (delay lines by source, gains, summers; red = internal feedback)</h3>
<div class="mc-hint">wheel: zoom &middot; drag: pan &middot; double-click: whole circuit &middot; hover a gain box for its gains</div>
<div id="mc-circuit"></div>
<h3 class="mc-sec">memory patch (source state &times; lag)</h3>
<canvas id="mc-heat" width="10" height="10"></canvas>
<div id="mc-heat-note" class="mc-hint"></div>
<h3 class="mc-sec">controller equations</h3>
<div id="mc-equations"></div>
</aside>
</div>
<script id="mc-data" type="application/json">{_json_for_script(data["summary"])}</script>
<script id="mc-detail" type="application/json">{_json_for_script(data["detail"])}</script>
<script>
/* {CYTOSCAPE} (MIT licence, The Cytoscape Consortium; see assets/cytoscape.LICENSE), inlined */
{_asset("cytoscape.min.js")}
</script>
<script>
{_asset("viewer.js")}
</script>
</body>
</html>
"""

