"""How the result objects show themselves: one-line summaries (their __repr__, at most 200
characters), HTML tables (_repr_html_) and SVG drawings (_repr_svg_) for notebooks. The classes
keep one-line methods that call these, so the display code lives in one place and imports nothing
heavy until something is shown."""

from __future__ import annotations

import html
import math

__all__ = ["REPR_LIMIT", "Drawing", "one_line", "plant_repr", "problem_repr", "maps_repr", "compiled_repr",
           "analysis_repr", "health_repr", "result_repr", "analysis_html", "result_html", "html_table"]

REPR_LIMIT = 200


def one_line(name: str, parts) -> str:
    """`name(part, part, ...)` on one line, cut to REPR_LIMIT characters with an ellipsis."""
    text = f"{name}({', '.join(str(p) for p in parts if p)})".replace("\n", " ")
    return text if len(text) <= REPR_LIMIT else text[:REPR_LIMIT - 4] + "...)"


def _g(value, spec: str = ".4g") -> str:
    if value is None:
        return "n/a"
    value = float(value)
    return format(value, spec) if math.isfinite(value) else str(value)


def _nodes(values, limit: int = 8) -> str:
    values = [int(v) for v in values]
    text = ", ".join(str(v) for v in values[:limit])
    return f"[{text}{', ...' if len(values) > limit else ''}]"


# ------------------------------------------------------------------ one-line reprs

def plant_repr(plant) -> str:
    return one_line("Plant", [repr(plant.name), f"{plant.n_nodes} nodes", f"{plant.n_states} states",
                              f"{plant.n_inputs} actuators at nodes {_nodes(plant.actuated_nodes)}",
                              f"{int(plant.A.nnz)} nonzeros in A"])


def problem_repr(problem) -> str:
    """The method and horizon, then every field that differs from its default (the defaults are
    SynthesisProblem's own, so this stays true when fields are added)."""
    import dataclasses

    parts = [repr(problem.method), f"horizon={problem.horizon}"]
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
    ratio = r["pathways"]["ratio"].get("realized")
    return one_line("Result", [
        f"{pl['name']} {pr['method']} T={pr['horizon']}", f"{pl['nodes']} nodes, {pl['inputs']} actuators",
        f"normalized cost {_g(r['cost']['normalized'])}", f"IFP/forward {_g(ratio, '.3g')}",
        f"memory {r['memory']['total']}", "causal" if r["causality"]["ok"] else "causality VIOLATED",
        f"spectral radius {_g(r['health']['spectral_radius'])}"])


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
            ("problem",), ("method", pr["method"]), ("horizon T", pr["horizon"]),
            ("locality d", "none" if pr["locality"] is None else pr["locality"]),
            ("comm speed c", "inf" if pr["comm_speed"] is None else f"{pr['comm_speed']:g}"),
            ("act delay a", pr["act_delay"]), ("FIR", pr["fir"]),
            ("cost",), ("H2", _g(c["h2"])), ("LQR", _g(c["lqr"])), ("normalized", _g(c["normalized"]))]
    rows += _analysis_rows(r)
    rows += [("health",), ("spectral radius", _g(h["spectral_radius"])), ("stable", h["stable"])]
    if h.get("warning"):
        rows.append(("warning", h["warning"]))
    return html_table(f"mesocircuit result: {pl['name']}", rows)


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
    from mesocircuit.errors import MesocircuitError

    try:
        return drawing(graph, edge_class=edge_class)._repr_svg_()
    except MesocircuitError:
        return None
