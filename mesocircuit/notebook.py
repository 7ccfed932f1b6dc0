"""How the result objects show themselves: one-line summaries (their __repr__, at most 200
characters), HTML tables (_repr_html_) and SVG drawings (_repr_svg_) for notebooks. The classes
keep one-line methods that call these, so the display code lives in one place and imports nothing
heavy until something is shown."""

from __future__ import annotations

import html

from mesocircuit.core.display import short_nodes, short_number

__all__ = ["REPR_LIMIT", "Drawing", "one_line", "plant_repr", "problem_repr", "maps_repr", "compiled_repr",
           "analysis_repr", "health_repr", "result_repr", "graph_repr", "ablation_repr", "sweep_repr",
           "analysis_html", "result_html", "maps_html", "health_html", "plant_html", "ablation_html", "sweep_html",
           "html_table", "maps_cost", "attach_displays"]

REPR_LIMIT = 200


def one_line(name: str, parts) -> str:
    """`name(part, part, ...)` on one line, cut to REPR_LIMIT characters with an ellipsis."""
    text = f"{name}({', '.join(str(p) for p in parts if p)})".replace("\n", " ")
    return text if len(text) <= REPR_LIMIT else text[:REPR_LIMIT - 4] + "...)"


_g, _nodes = short_number, short_nodes   # the notebook's names for the core formatters


# ------------------------------------------------------------------ one-line reprs

def plant_repr(plant) -> str:
    return one_line("Plant", [repr(plant.name), f"{plant.n_nodes} nodes", f"{plant.n_states} states",
                              f"{plant.n_inputs} actuators at nodes {_nodes(plant.actuated_nodes)}",
                              f"{int(plant.A.nnz)} nonzeros in A"])


def problem_repr(problem) -> str:
    """The method and horizon, then every field that differs from its default (the defaults are
    SynthesisProblem's own, so this stays true when fields are added)."""
    import dataclasses

    parts = [repr(str(problem.method)), f"horizon={problem.horizon}"]
    for f in dataclasses.fields(problem):
        if f.name in ("method", "horizon") or not f.repr:
            continue
        value = getattr(problem, f.name)
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING)
        try:
            same = bool(value == default)
        except (TypeError, ValueError):  # arrays compare element-wise
            same = False
        if not same:
            parts.append(f"{f.name}={_short_value(value)}")
    return one_line("SynthesisProblem", parts)


def _short_value(value) -> str:
    shape = getattr(value, "shape", None)
    if shape is not None and len(shape) > 0:
        return f"<{'x'.join(str(s) for s in shape)} matrix>"
    return repr(value)


def maps_repr(maps) -> str:
    plant = maps.plant
    return one_line("ClosedLoopMaps", [
        maps.method, repr(plant.name), f"n={maps.n_states}", f"m={maps.n_inputs}", f"T={maps.horizon}",
        f"H2 {_g(maps.h2_cost)}", f"normalized {_g(maps.normalized_cost)}",
        f"solver {maps.solver or 'n/a'}", maps.status])


def compiled_repr(compiled) -> str:
    graph = compiled.graph
    return one_line("CompiledController", [
        str(graph.method or "?"), f"{graph.n_nodes} nodes", f"{graph.n_blocks} blocks",
        f"{graph.n_edges} edges", f"gains kept {compiled.gains_kept}, dropped {compiled.gains_dropped} at tol "
        f"{compiled.tol:g}", f"realization error {_g(compiled.realization_error, '.1e')}"])


def _pathway_text(pathways) -> str:
    r = pathways.realized
    return f"forward {r['forward']}, predictive IFP {r['predictive_ifp']}, communicative IFP {r['communicative_ifp']}"


def analysis_repr(report) -> str:
    real = report.realization
    return one_line("AnalysisReport", [
        report.method, _pathway_text(report.pathways) + " (realized)", f"memory {report.memory.total}",
        "causal" if report.causality.ok else f"causality VIOLATED ({len(report.causality.violations)})",
        None if real is None else f"realization error {_g(real.max_error, '.1e')}"])


def health_repr(health) -> str:
    stable = {True: "internally stable", False: "UNSTABLE", None: None}[health.stable]
    return one_line("HealthReport", [health.method, f"spectral radius {_g(health.spectral_radius)}", stable,
                                     None if health.residual_norm is None else f"|Delta| {_g(health.residual_norm, '.2e')}"])


def result_repr(result) -> str:
    r = result.report
    pl, pr = r["plant"], r["problem"]
    pw = r["pathways"]   # a realization's own report may count IFPs without a ratio
    ratio = pw["ratio"].get("realized") if "ratio" in pw else (
        pw["internal_feedback"] / pw["realized"]["forward"] if pw["realized"]["forward"] else None)
    memory = r["memory"]["total"] if "total" in r["memory"] else r["memory"]["cells_total"] + r["memory"]["link_elements"]
    return one_line("Result", [
        f"{pl['name']} {pr.get('method', r.get('method'))} T={pr['horizon']}", f"{pl['nodes']} nodes, {pl['inputs']} actuators",
        f"normalized cost {_g(r['cost']['normalized'])}", f"IFP/forward {_g(ratio, '.3g')}",
        f"memory {memory}", "causal" if r["causality"]["ok"] else "causality VIOLATED",
        f"spectral radius {_g(r['health']['spectral_radius'])}"])


def graph_repr(graph) -> str:
    """A SignalGraph in one line: its sizes and provenance, never its arrays."""
    prov = getattr(graph, "provenance", None)
    horizon = getattr(prov, "horizon", None)
    return one_line("SignalGraph", [
        str(graph.method or "?"), f"{graph.n_nodes} nodes", f"{graph.n_states} states", f"{graph.n_inputs} actuators",
        f"{graph.n_blocks} blocks", f"{graph.n_edges} edges", None if horizon is None else f"T={horizon}"])


def _groups(result):
    return [(name, entries) for name, entries in (("classes", result.classes), ("nodes", result.nodes),
                                                  ("links", result.links)) if entries]


def ablation_repr(result) -> str:
    groups = ", ".join(f"{name} {len(e)} ({sum(not x.stable for x in e)} unstable)" for name, e in _groups(result))
    return one_line("AblationResult", [
        groups or "no ablations", f"intact H2 {_g(result.intact_h2)} (implemented loop, infinite horizon)",
        f"spectral radius {_g(result.intact_spectral_radius)}", f"{result.seconds:.1f} s"])


def sweep_repr(result) -> str:
    rows = result.rows
    bad = sum(not r.get("feasible") for r in rows)
    return one_line("SweepResult", [f"over {', '.join(result.keys)}", f"{len(rows)} points, {bad} infeasible",
                                    f"{result.seconds:.1f} s", "rows: .rows"])


def maps_cost(maps) -> dict:
    """The report's "cost" entries a ClosedLoopMaps knows by itself (H2, LQR, normalized), for views
    of a compiled controller that has its maps but no run() report."""
    from mesocircuit.analysis.report import json_number

    return {"h2": json_number(maps.h2_cost), "lqr": json_number(maps.lqr_cost),
            "normalized": json_number(maps.normalized_cost)}


# ------------------------------------------------------------------ HTML tables

def html_table(title: str, rows) -> str:
    """A two-column table: rows of (label, value), or (section,) to start a section."""
    out = [f'<table class="mesocircuit"><caption style="text-align:left"><b>{html.escape(title)}</b></caption>']
    for row in rows:
        if len(row) == 1:
            out.append(f'<tr><th colspan="2" style="text-align:left">{html.escape(str(row[0]))}</th></tr>')
        else:
            out.append(f'<tr><td style="text-align:left">{html.escape(str(row[0]))}</td>'
                       f'<td style="text-align:left">{html.escape(str(row[1]))}</td></tr>')
    out.append("</table>")
    return "".join(out)


def _analysis_rows(data: dict) -> list:
    pw = data["pathways"]
    rows = [("pathways (allowed / realized)",)]
    for key, label in (("forward", "forward"), ("predictive_ifp", "predictive IFP"),
                       ("communicative_ifp", "communicative IFP")):
        allowed = "n/a" if pw["allowed"] is None else pw["allowed"][key]
        rows.append((label, f"{allowed} / {pw['realized'][key]}"))
    ratio = pw["ratio"]
    rows.append(("IFP / forward", f"{_g(ratio.get('allowed'), '.3g')} / {_g(ratio.get('realized'), '.3g')}"))
    mem = data["memory"]
    rows += [("memory",), ("total elements", mem["total"]), ("cells at nodes", mem["cells_total"]),
             ("in links", mem["link_elements"]), ("per node", _nodes(mem["per_node"], 16))]
    cz = data["causality"]
    rows += [("causality",), ("ok", cz["ok"])]
    rows += [("violation", v) for v in cz["violations"][:10]]
    re_ = data["realization"]
    rows += [("realization",), ("max error", _g(re_["max_error"], ".1e")), ("steps", re_["steps"])]
    return rows


def analysis_html(report) -> str:
    return html_table(f"mesocircuit analysis ({report.method})", _analysis_rows(report.to_dict()))


def result_html(result) -> str:
    r = result.report
    pl, pr, c, h = r["plant"], r["problem"], r["cost"], r["health"]
    rows = [("plant",), ("name", pl["name"]), ("nodes / states / actuators", f"{pl['nodes']} / {pl['states']} / {pl['inputs']}"),
            ("actuated nodes (0-based)", _nodes(pl["actuated_nodes"], 16)),
            ("problem",), ("method", pr.get("method", r.get("method"))), ("horizon T", pr["horizon"]),
            ("locality d", "none" if pr["locality"] is None else pr["locality"]),
            ("comm speed c", "inf" if pr["comm_speed"] is None else f"{pr['comm_speed']:g}"),
            ("act delay a", pr["act_delay"]), ("FIR", pr["fir"]),
            ("cost",), ("H2", _g(c["h2"])), ("LQR", _g(c.get("lqr"))), ("normalized", _g(c["normalized"]))]
    from mesocircuit.realizations.base import hook_for

    rows += hook_for(result.compiled.graph, "analysis.html_rows", _analysis_rows)(r)   # a realization's own report
    rows += [("health",), ("spectral radius", _g(h["spectral_radius"])), ("stable", h["stable"])]
    if h.get("warning"):
        rows.append(("warning", h["warning"]))
    return html_table(f"mesocircuit result: {pl['name']}", rows)


def ablation_entry_repr(entry) -> str:
    return one_line("Ablation", [entry.group, repr(entry.removed), _entry_text(entry),
                                 f"{int(entry.gains.size)} gains removed"])


def compiled_html(compiled, height: int = 760) -> str:
    """A compiled controller in a notebook: the viewer (in an iframe) with the costs its maps know
    (H2, LQR, normalized) in the summary, beside the analysis of its graph."""
    from mesocircuit.analysis import analyze
    from mesocircuit.realizations.base import hook_for
    from mesocircuit.viewer import html_for_graph, notebook_iframe

    if hook_for(compiled.graph, "analysis.report_dict") is not None:   # its own passes (viewer.to_html asks them)
        return notebook_iframe(compiled, height)
    analysis = analyze(compiled.graph, maps=compiled.maps, realization=False)
    report = analysis.to_dict()
    report["cost"] = maps_cost(compiled.maps)
    page = html_for_graph(compiled.graph, report, str(compiled.maps.plant.name), analysis=analysis)
    return (f'<iframe srcdoc="{html.escape(page, quote=True)}" style="width: 100%; height: {int(height)}px; '
            f'border: 1px solid #ddd" sandbox="allow-scripts"></iframe>')


def maps_html(maps) -> str:
    plant = maps.plant
    rows = [("method", maps.method), ("plant", f"{plant.name}: {maps.n_states} states, {maps.n_inputs} actuators"),
            ("horizon T", maps.horizon), ("H2 (designed maps, k = 0..T)", _g(maps.h2_cost)),
            ("LQR", _g(maps.lqr_cost)), ("normalized", _g(maps.normalized_cost)),
            ("solver", f"{maps.solver or 'n/a'} ({maps.status})")]
    residual = getattr(maps, "residual_norm", None)
    if residual is not None:
        rows.append(("truncation residual ||Delta_T||_F", _g(residual, ".2e")))
    rows += [("note", note) for note in getattr(maps, "notes", ())]
    return html_table(f"ClosedLoopMaps ({maps.method}, {plant.name})", rows)


def health_html(health) -> str:
    stable = {True: "internally stable", False: "UNSTABLE", None: "undecided"}[health.stable]
    rows = [("method", health.method or "n/a"), ("spectral radius", _g(health.spectral_radius)),
            ("bracket", f"[{_g(health.bounds[0])}, {_g(health.bounds[1])}]" if health.bounds else "n/a"),
            ("verdict", stable), ("exact", health.exact), ("how", health.note)]
    if health.residual_norm is not None:
        rows.append((f"||Delta_T|| ({health.residual_norm_kind})", _g(health.residual_norm, ".2e")))
    warning = getattr(health, "warning", None)
    if warning:
        rows.append(("warning", warning))
    return html_table("HealthReport: the implemented closed loop", rows)


def plant_html(plant) -> str:
    rows = [("nodes / states / actuators", f"{plant.n_nodes} / {plant.n_states} / {plant.n_inputs}"),
            ("actuated nodes (0-based)", _nodes(plant.actuated_nodes, 16)),
            ("nonzeros in A / B", f"{int(plant.A.nnz)} / {int(plant.B.nnz)}"),
            ("topology edges", plant.topology.number_of_edges())]
    return html_table(f"Plant {plant.name}", rows)


def _entry_text(e) -> str:
    if not e.stable:
        return f"UNSTABLE (spectral radius {_g(e.spectral_radius)})"
    return f"cost x{e.cost_ratio:.6f} (spectral radius {_g(e.spectral_radius, '.3f')})"


def ablation_html(result, shown: int = 8) -> str:
    designed = getattr(result.maps, "h2_cost", None)
    rows = [("intact loop",), ("H2 (implemented loop, infinite horizon)", _g(result.intact_h2)),
            ("H2 (designed maps, k = 0..T)", _g(designed)), ("spectral radius", _g(result.intact_spectral_radius)),
            ("horizon of the cost", f"{result.horizon} steps")]
    for name, entries in _groups(result):
        rows.append((f"{name}: {len(entries)} ablations, {sum(not e.stable for e in entries)} unstable",))
        worst = sorted(entries, key=lambda e: (e.stable, -(e.cost_ratio or 0.0)))[:shown]
        rows += [(e.removed, _entry_text(e)) for e in worst]
        if len(entries) > shown:
            rows.append((f"... {len(entries) - shown} more", "the costliest are shown; .to_dict() has all"))
    return html_table("AblationResult", rows)


def sweep_html(result, limit: int = 50) -> str:
    cols = list(result.keys) + ["feasible", "cause", "h2", "normalized", "forward", "predictive_ifp",
                                "communicative_ifp", "memory_total"]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = []
    for row in result.rows[:limit]:
        cells = []
        for c in cols:
            v = row.get(c)
            text = "" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))
            title = f' title="{html.escape(row.get("reason") or "", quote=True)}"' if c == "cause" else ""
            cells.append(f"<td{title}>{html.escape(text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    more = f"<caption>... {len(result.rows) - limit} more rows (.rows)</caption>" if len(result.rows) > limit else ""
    return (f'<table class="mesocircuit"><caption style="text-align:left"><b>{html.escape(sweep_repr(result))}'
            f'</b></caption><tr>{head}</tr>{"".join(body)}{more}</table>')


# ------------------------------------------------------------------ registration

# (module, class, attribute, function in this module): displays for classes defined elsewhere that
# do not (yet) call this module themselves; attached once their module is imported
_DISPLAYS = (
    ("mesocircuit.graph.ir", "SignalGraph", "__repr__", "graph_repr"),
    ("mesocircuit.experiments.ablation", "AblationResult", "__repr__", "ablation_repr"),
    ("mesocircuit.experiments.ablation", "AblationResult", "_repr_html_", "ablation_html"),
    ("mesocircuit.experiments.ablation", "Ablation", "__repr__", "ablation_entry_repr"),
    ("mesocircuit.realizations.compile", "CompiledController", "_repr_html_", "compiled_html"),
    ("mesocircuit.synthesis.maps", "ClosedLoopMaps", "_repr_html_", "maps_html"),
    ("mesocircuit.analysis.health", "HealthReport", "_repr_html_", "health_html"),
    ("mesocircuit.synthesis.plant", "Plant", "_repr_html_", "plant_html"),
)


def attach_displays() -> None:
    """Give every public result class in an imported module its one-line repr and HTML table
    (classes whose module is not imported yet cannot have instances; call again later)."""
    import sys

    here = sys.modules[__name__]
    for module, cls_name, attribute, func in _DISPLAYS:
        mod = sys.modules.get(module)
        cls = getattr(mod, cls_name, None) if mod is not None else None
        if cls is None or getattr(cls, f"_mesocircuit_{attribute}", False):
            continue
        function = getattr(here, func)
        setattr(cls, attribute, lambda self, _f=function: _f(self))
        setattr(cls, f"_mesocircuit_{attribute}", True)


# ------------------------------------------------------------------ drawings

class Drawing:
    """A drawing of a compiled controller (network view, or one node's mesocircuit) that a notebook
    shows as SVG. `source` is the DOT text; `svg()` the SVG bytes; `save(path)` writes .svg or .dot."""

    def __init__(self, dot, title: str):
        self.dot = dot
        self.title = title

    @property
    def source(self) -> str:
        return self.dot.source

    def svg(self) -> bytes:
        from mesocircuit.graph.export_dot import svg_bytes

        return svg_bytes(self.dot)

    def save(self, path):
        """Write the SVG (or, for a .dot path, the DOT source) atomically; returns the path."""
        from pathlib import Path

        from mesocircuit.graph.export_dot import render_svg, write_dot

        return write_dot(self.dot, path) if Path(path).suffix == ".dot" else render_svg(self.dot, path)

    def _repr_svg_(self) -> str:
        return self.svg().decode("utf-8")

    def __repr__(self) -> str:
        return one_line("Drawing", [self.title, f"{len(self.source)} characters of DOT"])


def drawing(graph, node=None, edge_class=None) -> Drawing:
    from mesocircuit.graph.export_dot import to_dot

    dot = to_dot(graph, node=node, edge_class=edge_class)
    return Drawing(dot, "network view" if node is None else f"node {node}")


def network_svg_or_none(graph, edge_class=None) -> str | None:
    """The network view's SVG for _repr_svg_, or None (the text repr) when the network is too
    large to draw or the drawing cannot be rendered."""
    from mesocircuit.core.errors import MesocircuitError

    try:
        return drawing(graph, edge_class=edge_class)._repr_svg_()
    except MesocircuitError:
        return None
