"""How the experiments' results show themselves: the one-line reprs and HTML tables of AblationResult
(and of one Ablation) and of SweepResult (the classes' __repr__ and _repr_html_ call these)."""

from __future__ import annotations

import html

from mesocircuit.core.display import html_table, one_line, short_number

__all__ = ["ablation_repr", "ablation_html", "ablation_entry_repr", "sweep_repr", "sweep_html"]


def _groups(result):
    return [(name, entries) for name, entries in (("classes", result.classes), ("nodes", result.nodes),
                                                  ("links", result.links)) if entries]


def _entry_text(e) -> str:
    if not e.stable:
        return f"UNSTABLE (spectral radius {short_number(e.spectral_radius)})"
    return f"cost x{e.cost_ratio:.6f} (spectral radius {short_number(e.spectral_radius, '.3f')})"


def ablation_repr(result) -> str:
    """An AblationResult in one line: the ablations per group (how many unstable), the intact loop, the time."""
    groups = ", ".join(f"{name} {len(e)} ({sum(not x.stable for x in e)} unstable)" for name, e in _groups(result))
    return one_line("AblationResult", [
        groups or "no ablations", f"intact H2 {short_number(result.intact_h2)} (implemented loop, infinite horizon)",
        f"spectral radius {short_number(result.intact_spectral_radius)}", f"{result.seconds:.1f} s"])


def ablation_entry_repr(entry) -> str:
    """One Ablation in one line: what was removed, what it cost, how many gains."""
    return one_line("Ablation", [entry.group, repr(entry.removed), _entry_text(entry),
                                 f"{int(entry.gains.size)} gains removed"])


def ablation_html(result, shown: int = 8) -> str:
    """An AblationResult as a notebook table: the intact loop, then per group the `shown` costliest removals."""
    designed = getattr(result.maps, "h2_cost", None)
    rows = [("intact loop",), ("H2 (implemented loop, infinite horizon)", short_number(result.intact_h2)),
            ("H2 (designed maps, k = 0..T)", short_number(designed)),
            ("spectral radius", short_number(result.intact_spectral_radius)),
            ("horizon of the cost", f"{result.horizon} steps")]
    for name, entries in _groups(result):
        rows.append((f"{name}: {len(entries)} ablations, {sum(not e.stable for e in entries)} unstable",))
        worst = sorted(entries, key=lambda e: (e.stable, -(e.cost_ratio or 0.0)))[:shown]
        rows += [(e.removed, _entry_text(e)) for e in worst]
        if len(entries) > shown:
            rows.append((f"... {len(entries) - shown} more", "the costliest are shown; .to_dict() has all"))
    return html_table("AblationResult", rows)


def sweep_repr(result) -> str:
    """A SweepResult in one line: what it varied, how many points (how many infeasible), the time."""
    rows = result.rows
    bad = sum(not r.get("feasible") for r in rows)
    return one_line("SweepResult", [f"over {', '.join(result.keys)}", f"{len(rows)} points, {bad} infeasible",
                                    f"{result.seconds:.1f} s", "rows: .rows"])


def sweep_html(result, limit: int = 50) -> str:
    """A SweepResult as a notebook table: one row per point (the first `limit`), the cause's reason as a tooltip."""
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
