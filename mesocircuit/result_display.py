"""How a run's Result shows itself: its one-line repr and its notebook table, read from its JSON report
(the Result's __repr__ and _repr_html_ call these)."""

from __future__ import annotations

from mesocircuit.analysis.display import analysis_rows
from mesocircuit.core.display import html_table, one_line, short_nodes, short_number
from mesocircuit.realizations.base import hook_for

__all__ = ["result_repr", "result_html"]


def result_repr(result) -> str:
    """A Result in one line: plant, method, horizon, sizes, normalized cost, IFP/forward, memory,
    causality, spectral radius."""
    r = result.report
    pl, pr = r["plant"], r["problem"]
    pw = r["pathways"]   # a realization's own report may count IFPs without a ratio
    ratio = pw["ratio"].get("realized") if "ratio" in pw else (
        pw["internal_feedback"] / pw["realized"]["forward"] if pw["realized"]["forward"] else None)
    memory = r["memory"]["total"] if "total" in r["memory"] else r["memory"]["cells_total"] + r["memory"]["link_elements"]
    return one_line("Result", [
        f"{pl['name']} {pr.get('method', r.get('method'))} T={pr['horizon']}", f"{pl['nodes']} nodes, {pl['inputs']} actuators",
        f"normalized cost {short_number(r['cost']['normalized'])}", f"IFP/forward {short_number(ratio, '.3g')}",
        f"memory {memory}", "causal" if r["causality"]["ok"] else "causality VIOLATED",
        f"spectral radius {short_number(r['health']['spectral_radius'])}"])


def result_html(result) -> str:
    """A Result as a notebook table: plant, problem, cost, the analysis (a realization's own rows when it
    has them) and health."""
    r = result.report
    pl, pr, c, h = r["plant"], r["problem"], r["cost"], r["health"]
    rows = [("plant",), ("name", pl["name"]), ("nodes / states / actuators", f"{pl['nodes']} / {pl['states']} / {pl['inputs']}"),
            ("actuated nodes (0-based)", short_nodes(pl["actuated_nodes"], 16)),
            ("problem",), ("method", pr.get("method", r.get("method"))), ("horizon T", pr["horizon"]),
            ("locality d", "none" if pr["locality"] is None else pr["locality"]),
            ("comm speed c", "inf" if pr["comm_speed"] is None else f"{pr['comm_speed']:g}"),
            ("act delay a", pr["act_delay"]), ("FIR", pr["fir"]),
            ("cost",), ("H2", short_number(c["h2"])), ("LQR", short_number(c.get("lqr"))),
            ("normalized", short_number(c["normalized"]))]
    rows += hook_for(result.compiled.graph, "analysis.html_rows", analysis_rows)(r)   # a realization's own report
    rows += [("health",), ("spectral radius", short_number(h["spectral_radius"])), ("stable", h["stable"])]
    if h.get("warning"):
        rows.append(("warning", h["warning"]))
    return html_table(f"mesocircuit result: {pl['name']}", rows)
