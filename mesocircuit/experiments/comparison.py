"""The result of `compare` (experiments/compare.py): its rows, and their text table, JSON (schema
mesocircuit.compare/1, the contract in compare.py's docstring), CSV and figure."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field

__all__ = ["Comparison", "COMPARE_SCHEMA", "ROW_KEYS", "EXTRA_ROW_KEYS", "OUTPUT_FEEDBACK", "json_value"]

COMPARE_SCHEMA = "mesocircuit.compare/1"
ROW_KEYS = ("realization", "forward", "predictive_ifp", "communicative_ifp", "sensor_sharing_links", "memory_cells",
            "link_elements", "signals_per_step", "max_signals_per_link", "multiply_adds", "spectral_radius", "stable",
            "cost_ratio", "ifp_over_forward")
# additive fields of each row (JSON and CSV), after ROW_KEYS (implemented_h2 first, where the CSV always had it)
EXTRA_ROW_KEYS = ("implemented_h2", "feedback", "designed_h2", "spectral_radius_text")
OUTPUT_FEEDBACK = "output-feedback"


@dataclass(frozen=True, eq=False)
class Comparison:
    """`rows`: one dict per realization (keys ROW_KEYS, plus `feedback`, `implemented_h2`, `designed_h2`,
    `note`); `refused`: realization -> why it cannot be built for this design; `plant`, `problem`: what
    was compared (names and parameters, for the table's title); `output_feedback`: the measurement and
    designed cost of the output-feedback row's design (None when it was not asked for)."""

    rows: tuple
    refused: dict
    plant: str
    problem: str
    designed_h2: float
    extras: dict = field(default_factory=dict, repr=False)
    output_feedback: dict | None = None
    # realization -> the health fields of its unstable loop (experiments/stability.checked_warning: warning,
    # finding, checked advice); filled by compare(spec), which can re-solve the spec
    warnings: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The JSON contract: {"schema": "mesocircuit.compare/1", "rows": [{ROW_KEYS...}, ...]} plus
        the refused realizations, the designed H2 and each row's feedback, designed and implemented H2
        (additive fields: module docstring)."""
        out = {"schema": COMPARE_SCHEMA, "plant": self.plant, "problem": self.problem,
               "designed_h2": json_value(self.designed_h2),
               "rows": [{k: json_value(r[k]) for k in ROW_KEYS + EXTRA_ROW_KEYS + ("note",) + (
                   ("controller",) if "controller" in r else ())} for r in self.rows],
               "refused": dict(self.refused), "warnings": dict(self.warnings)}
        if self.output_feedback is not None:
            out["output_feedback"] = {k: json_value(v) for k, v in self.output_feedback.items()}
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=False) + "\n"

    def to_csv(self) -> str:
        """One line per row, the JSON rows' keys as the header (empty cells for null)."""
        buf = io.StringIO()
        keys = ROW_KEYS + EXTRA_ROW_KEYS
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(keys)
        for row in self.to_dict()["rows"]:
            w.writerow(["" if row[k] is None else _csv_cell(row[k]) for k in keys])
        return buf.getvalue()

    def table(self) -> str:
        """The text table the command prints."""
        head = ("realization", "fwd", "pred", "comm", "share", "cells", "link el", "signals", "max/link", "mult-adds",
                "rho", "H2 impl/design", "IFP>fwd")
        lines = [f"mesocircuit compare: {self.plant}, {self.problem}; designed H2 {self.designed_h2:.4f}"]
        of = self.output_feedback
        if of is not None:
            designed = "" if of["designed_h2"] is None else f"; designed H2 {of['designed_h2']:.4f}"
            lines.append(f"  with output feedback: sensed {of['sensed']} ({of['sensors']} sensors), sigma_w = "
                         f"{of['sigma_w']:g}, sigma_v = {of['sigma_v']:g}{designed}")
        body = []
        for r in self.rows:
            rho = r.get("spectral_radius_text") or ("n/a" if r["spectral_radius"] is None
                                                    else f"{r['spectral_radius']:.4f}")
            verdict = {True: "", False: " UNSTABLE", None: " ?"}[r["stable"]]
            ratio = r["cost_ratio"]
            ratio_text = "inf" if ratio is not None and math.isinf(ratio) else ("n/a" if ratio is None or
                                                                              math.isnan(ratio) else f"{ratio:.4f}")
            body.append((str(r["realization"]), r["forward"], r["predictive_ifp"], r["communicative_ifp"],
                         _cell(r["sensor_sharing_links"]), r["memory_cells"], r["link_elements"], r["signals_per_step"],
                         r["max_signals_per_link"], r["multiply_adds"], rho + verdict, ratio_text,
                         "yes" if r["ifp_over_forward"] else "no"))
        widths = [max(len(str(x)) for x in col) for col in zip(head, *body)]
        fmt = lambda cells: "  " + "  ".join(str(c).rjust(w) if i else str(c).ljust(w)  # noqa: E731
                                             for i, (c, w) in enumerate(zip(cells, widths)))
        lines.append(fmt(head))
        lines += [fmt(b) for b in body]
        for r in self.rows:
            if r["note"]:
                lines.append(f"  note: {r['realization']}: {r['note']}")
        for name, why in self.refused.items():
            lines.append(f"  refused: {name}: {why}")
        if self.warnings:
            from mesocircuit.experiments.stability import warning_block

            groups: dict = {}   # realizations with one loop (patch, wires, broadcast) share one WARNING
            for name, h in self.warnings.items():
                groups.setdefault(h["warning"], ([], h))[0].append(name)
            for names, h in groups.values():
                lines += warning_block(h, head=f"  WARNING    {', '.join(names)}: ", indent="             ")
        holds = [r["ifp_over_forward"] for r in self.rows]
        if holds:
            lines.append("  IFPs outnumber forward paths in " + ("every realization" if all(holds) else
                         f"{sum(holds)} of {len(holds)} realizations"))
        return "\n".join(lines)

    def figure(self):
        """Grouped bars per realization: memory (cells at nodes, link elements) and communication
        (signals per step, multiply-adds per step), log scale; an unstable loop's group is hatched and
        labelled. A matplotlib Figure (not pyplot: nothing global is touched)."""
        import numpy as np
        from matplotlib.figure import Figure

        names = [str(r["realization"]) for r in self.rows]
        series = (("memory cells", "memory_cells"), ("link elements", "link_elements"),
                  ("signals / step", "signals_per_step"), ("multiply-adds / step", "multiply_adds"))
        fig = Figure(figsize=(2.2 + 1.6 * len(names), 4.0))
        ax = fig.add_subplot(1, 1, 1)
        x = np.arange(len(names))
        width = 0.8 / len(series)
        for s, (label, key) in enumerate(series):
            vals = np.array([max(float(r[key]), 0.0) for r in self.rows])
            bars = ax.bar(x + (s - (len(series) - 1) / 2) * width, np.maximum(vals, 0.5), width, label=label)
            for bar, r in zip(bars, self.rows):
                if r["stable"] is not True:
                    bar.set_hatch("//")
        ax.set_yscale("log")
        ax.set_xticks(x)
        labels = []
        for r in self.rows:
            rho = r["spectral_radius"]
            tag = "" if r["stable"] is True else ("\nUNSTABLE" if r["stable"] is False else "\nundecided")
            labels.append(f"{r['realization']}\nrho = {rho:.3g}{tag}" if rho is not None else f"{r['realization']}{tag}")
        ax.set_xticklabels(labels)
        for tick, r in zip(ax.get_xticklabels(), self.rows):
            if r["stable"] is not True:
                tick.set_color("tab:red")
        ax.set_ylabel("count (log scale)")
        from mesocircuit.figures.render import plain_text

        what = "state- and output-feedback circuits" if self.output_feedback is not None else \
            "realizations of one design"
        ax.set_title(plain_text(f"{self.plant}: {what} (hatched: loop not internally stable)"), fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        return fig

    def __repr__(self) -> str:
        return f"<Comparison of {len(self.rows)} realizations of {self.plant}; refused {sorted(self.refused)}>"


def json_value(v):
    """`v` JSON-safe, as the report writes numbers: numpy scalars as Python ones, a non-finite float as
    null (an unstable loop's implemented H2 and cost ratio; `stable` says why)."""
    import numpy as np

    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    return v


def _csv_cell(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else v


def _cell(v) -> str:
    return "n/a" if v is None else str(v)
