"""`mesocircuit compare SPEC` and `mc.compare(spec)`: every realization of one design side by side
(conventions section 8). The design is synthesized once; each realization the method offers (an SLS
design: patch, wires, broadcast, plant model; LQR and M-Design: their one) is compiled from the same
maps with the same tolerance and measured with the passes every compiled graph goes through: pathway
counts, memory, signals sent, multiply-adds per step, the implemented loop's spectral radius, and the
implemented H2 cost against the designed one. A realization the design cannot have (the plant model
where a + ceil(1/c) > 2) is listed as refused, with the reason, instead of a row.

The implemented H2 cost is the H2 norm of the closed loop of the compiled controller and the plant,
from w to (Q^1/2 x, R_u^1/2 u), infinite horizon: the sum over k of the weighted responses to a unit
impulse at every state, run by the realization's own equations (realizations/*.response, which the
realization check holds equal to executing the graph) until they have decayed (the tail below 1e-9
of the sum, the number of steps chosen from the loop's spectral radius); realizations holding the
same gains in the same loop (patch, wires, broadcast) share one run. Where the loop is not
internally stable it is inf (NaN where stability is undecided; both null in the JSON and CSV). `cost_ratio` is implemented /
designed (the designed cost counts k = 0..T, as the synthesis reports it).

Output feedback (conventions section 9) adds one row for the same plant and constraints: the spec's
`synthesis.feedback = "output"` (the command line's `--feedback output`, with `--sensed`,
`--measurement-noise`, `--process-noise` as for compile), `compare(spec, output_feedback=True)` or the
realization name "output-feedback" among `realizations` synthesizes the four maps R, N, M, L, compiles
them through realizations/output_feedback.py and measures that circuit with the same columns: its
pathways at the same granularity (analysis/outfb.py; `sensor_sharing_links` = ordered node pairs
where a node reads another node's measurement y, the y links of section 9), memory (beta and y
cells), the links carrying beta and y (one signal each per step), its multiply-adds (R, M, N, L
gains; the plant's C is not the controller's), its loop's spectral radius (realizations/
output_feedback.outfb_health) and its implemented H2 over its own designed H2 (the same sum, with
unit impulses in w weighted sigma_w^2 and in v weighted sigma_v^2). The state-feedback rows stay as
they are: the two circuits side by side. A design that does not exist (sensed too sparsely) is listed
as refused, with the reason.

Controller refinement (the spec's [refine] table, `--refine-order`; synthesis/refine.py) adds the refined
controller's rows after the synthesized one's, each named "<realization>, refined Tc=<order>", with
`controller` "refined" (the synthesized rows: "synthesized") and the synthesized design's H2 as its
designed H2, so its cost ratio is what refinement cost.

JSON contract (mesocircuit.compare/1): every row has the keys ROW_KEYS; fields beyond them are
additive and readers of /1 may ignore them: per row `feedback` ("state" or "output"), `designed_h2`,
`implemented_h2`, `note`; at the top `plant`, `problem`, `designed_h2` (the state-feedback design's),
`refused`, and `output_feedback` (measurement and designed cost) when that row was asked for.

This module owns the comparison, its table, JSON (schema mesocircuit.compare/1), CSV and figure, and
the command line of `compare` (cli.py registers it).
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from mesocircuit.core.errors import InputError

__all__ = ["Comparison", "compare", "compare_maps", "output_feedback_row", "implemented_h2_of", "COMPARE_SCHEMA",
           "ROW_KEYS", "add_parser", "cmd_compare"]

COMPARE_SCHEMA = "mesocircuit.compare/1"
ROW_KEYS = ("realization", "forward", "predictive_ifp", "communicative_ifp", "sensor_sharing_links", "memory_cells",
            "link_elements", "signals_per_step", "max_signals_per_link", "multiply_adds", "spectral_radius", "stable",
            "cost_ratio", "ifp_over_forward")
# additive fields of each row (JSON and CSV), after ROW_KEYS (implemented_h2 first, where the CSV always had it)
EXTRA_ROW_KEYS = ("implemented_h2", "feedback", "designed_h2", "spectral_radius_text")
OUTPUT_FEEDBACK = "output-feedback"
# the implemented H2 runs until the tail of the impulse responses is below this fraction of the sum
H2_TAIL = 1e-9
# and at most this many steps past the horizon (a loop that decays slower is reported with a note)
H2_MAX_EXTRA_STEPS = 4000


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
               "designed_h2": _num(self.designed_h2),
               "rows": [{k: _num(r[k]) for k in ROW_KEYS + EXTRA_ROW_KEYS + ("note",) + (
                   ("controller",) if "controller" in r else ())} for r in self.rows],
               "refused": dict(self.refused), "warnings": dict(self.warnings)}
        if self.output_feedback is not None:
            out["output_feedback"] = {k: _num(v) for k, v in self.output_feedback.items()}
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


def compare(spec, realizations=None, output_feedback: bool | None = None) -> Comparison:
    """Every realization of a spec's design, compiled and analysed side by side, from one synthesis.

    For SLS the realizations are "patch", "wires", "broadcast" and "plant-model"; other methods
    have one. Each row holds a realization's pathway counts, memory, realization error, health
    and implemented cost.

    Parameters
    ----------
    spec : Spec or str or pathlib.Path
        A Spec, or a spec file's path.
    realizations : sequence of str, optional
        The realizations to compare (default: every one the method offers; "output-feedback"
        adds the output-feedback row).
    output_feedback : bool, optional
        Also synthesize the output-feedback design of the same plant and constraints (the spec's
        sensed nodes and noises) and add its row (None: when the spec says feedback = "output",
        or "output-feedback" is among `realizations`).

    Returns
    -------
    Comparison
        ``rows`` (one dict per realization), ``refused`` (realizations refused, with why),
        ``table()``, ``to_dict()``, ``to_json()``, ``to_csv()`` and ``figure()``.

    Raises
    ------
    TypeError
        `spec` is neither a Spec nor a path.
    InputError
        An unknown realization, or output feedback for a method other than SLS.
    InfeasibleError, SolverError
        As `synthesize` raises them.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> comparison = mc.compare(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> [row["realization"] for row in comparison.rows]
    ['patch', 'wires', 'broadcast', 'plant-model']
    """
    from mesocircuit.spec.controller import synthesize_spec
    from mesocircuit.core.methods import DEFAULT_REALIZATION, SLS_REALIZATIONS, Method, realization_of
    from mesocircuit.spec import Spec, load_spec

    if isinstance(spec, (str, Path)):
        spec = load_spec(spec)
    if not isinstance(spec, Spec):
        raise TypeError(f"compare needs a Spec (from load_spec or spec_from_options) or a spec file path, "
                        f"got {type(spec).__name__}")
    method = Method(spec.problem.method)
    offered = SLS_REALIZATIONS if method == Method.SLS else (DEFAULT_REALIZATION[method],)
    if realizations is None:
        chosen = offered
    else:
        try:
            chosen = tuple(realization_of(r, method) for r in realizations)
        except ValueError as exc:
            raise InputError(f"compare: {exc}") from None
    if output_feedback is None:
        output_feedback = spec.values.get("synthesis.feedback") == "output" or OUTPUT_FEEDBACK in chosen
    chosen = tuple(r for r in chosen if r != OUTPUT_FEEDBACK)
    if output_feedback and method != Method.SLS:
        raise InputError(f"compare: output feedback is synthesized by SLS; method '{method.value}' has no "
                         f"output-feedback form (use method 'sls', or feedback = \"state\")")
    maps = synthesize_spec(spec)   # the size guard, then one synthesis for every realization
    if maps.refine is not None:   # [refine]: the synthesized controller's rows, then the refined one's
        result = _with_refined(compare_maps(maps.refine.target, tol=spec.compile_tol, realizations=chosen), maps,
                               spec.compile_tol, chosen)
    else:
        result = compare_maps(maps, tol=spec.compile_tol, realizations=chosen)
    meas = None
    if output_feedback:
        result, meas = _with_output_feedback(result, spec)
        from mesocircuit.experiments.iop_row import with_iop   # an open-loop stable plant: the IOP's circuit too

        result = with_iop(result, spec, meas, implemented_h2_of)
    return _with_warnings(result, spec, meas)


def _with_warnings(result: Comparison, spec, meas) -> Comparison:
    """`result` with a WARNING per unstable row, as compile gives it: the loops of the SLS recursion (patch,
    wires, broadcast share one design, so one set of checked remedies) and output feedback's get remedies
    re-solved and checked (experiments/stability.py); plant-model's is structural, checked by the table itself
    (the patch row's verdict)."""
    from mesocircuit.experiments.stability import checked_warning, outfb_finding, stability_advice

    warnings, advice = {}, None
    by_name = {r["realization"]: r for r in result.rows}
    for r in result.rows:
        if r["stable"] is not False:
            continue
        name, health = r["realization"], result.extras.get("health", {}).get(r["realization"])
        if health is None:
            continue
        if name == OUTPUT_FEEDBACK:
            warnings[name] = checked_warning(spec, health, outfb_finding(health), meas=meas)
        elif health.delta_radius is None:   # a loop that keeps the plant's modes (plant-model)
            patch = by_name.get("patch")
            verdict = "stable" if patch is not None and patch["stable"] else "not stable either: see its remedies"
            checked = "" if patch is None else f" (checked: the patch row here is {verdict})"
            warnings[name] = {"warning": health.warning + checked}
        else:
            if advice is None:
                advice = stability_advice(spec)
            warnings[name] = checked_warning(spec, health, advice=advice)
    if not warnings:
        return result
    return replace(result, warnings=warnings)


def _with_refined(result: Comparison, refined, tol, chosen) -> Comparison:
    """`result` (the synthesized design's rows) with the refined controller's rows appended, each named
    "<realization>, refined Tc=<order>" (`controller` "refined"; the synthesized rows say "synthesized"). A
    refined row's designed H2 is the synthesized design's, so its cost ratio says what refinement cost."""
    extra = compare_maps(refined, tol=tol, realizations=chosen)
    order = refined.refine.problem.order
    target = float(refined.refine.target.h2_cost)
    rows = [dict(r, controller="synthesized") for r in result.rows]
    rows += [dict(r, realization=f"{r['realization']}, refined Tc={order}", controller="refined", designed_h2=target,
                  cost_ratio=r["implemented_h2"] / target if target > 0 else math.nan) for r in extra.rows]
    refused = dict(result.refused)
    refused.update({f"{name}, refined Tc={order}": why for name, why in extra.refused.items()})
    extras = dict(result.extras)
    if "health" in extra.extras:   # the refined rows' health, under their names (their warnings read it)
        extras["health"] = {**result.extras.get("health", {}),
                            **{f"{name}, refined Tc={order}": h for name, h in extra.extras["health"].items()}}
    return replace(result, rows=tuple(rows), refused=refused, extras=extras)


def _with_output_feedback(result: Comparison, spec) -> Comparison:
    """`result` with the output-feedback row of the spec's plant and constraints appended (or refused,
    with the reason, where no such design exists)."""
    from mesocircuit.core.errors import InfeasibleError
    from mesocircuit.spec.controller import output_feedback_measurement
    from mesocircuit.synthesis.outfb.solve import synthesize_output_feedback

    values = spec.values
    meas = output_feedback_measurement(spec, values.get("synthesis.sensed"),
                                       sigma_v=values.get("synthesis.measurement_noise", 0.1),
                                       sigma_w=values.get("synthesis.process_noise", 1.0))
    info = {"sensed": meas.sensed or "custom", "sensors": int(meas.n_sensors), "sigma_w": float(meas.sigma_w),
            "sigma_v": float(meas.sigma_v), "designed_h2": None, "normalized_cost": None}
    rows, refused, extras = list(result.rows), dict(result.refused), dict(result.extras)
    try:
        maps = synthesize_output_feedback(spec.plant, spec.problem, meas)
    except InfeasibleError as exc:
        lines = str(exc).splitlines()   # the finding and its checked remedies, on one line
        refused[OUTPUT_FEEDBACK] = "; ".join([lines[0]] + [ln.strip() for ln in lines[1:] if ln.strip().startswith("try:")])
    else:
        row, health = _output_feedback_row(maps, tol=spec.compile_tol)
        rows.append(row)
        info.update(designed_h2=float(maps.h2_cost), normalized_cost=maps.normalized_cost)
        extras["health"] = {**extras.get("health", {}), OUTPUT_FEEDBACK: health}
        if health.stable is False:
            from mesocircuit.experiments.stability import NOT_MEANINGFUL

            info.update(normalized_meaningful=False, normalized_note=NOT_MEANINGFUL)
    return Comparison(rows=tuple(rows), refused=refused, plant=result.plant, problem=result.problem,
                      designed_h2=result.designed_h2, extras=extras, output_feedback=info), meas


def output_feedback_row(maps, tol: float | None = None) -> dict:
    """The comparison row of output-feedback maps (OutputFeedbackMaps), compiled with `tol` (None: the
    compiler's default): the columns of ROW_KEYS measured on the section 9 circuit (module docstring)."""
    return _output_feedback_row(maps, tol)[0]


def _output_feedback_row(maps, tol: float | None = None) -> tuple:
    """(output_feedback_row's row, the loop's HealthReport)."""
    import numpy as np

    from mesocircuit.analysis.outfb import outfb_memory, outfb_pathways
    from mesocircuit.realizations.compile import DEFAULT_TOL
    from mesocircuit.graph.ir import Role
    from mesocircuit.graph.kinds import ValueKind, kind_is
    from mesocircuit.realizations.compile import compile_maps
    from mesocircuit.realizations import realization_of_graph

    compiled = compile_maps(maps, tol=DEFAULT_TOL if tol is None else tol)
    graph = compiled.graph
    realized = outfb_pathways(graph, maps).realized
    mem = outfb_memory(graph)
    health = realization_of_graph(graph, "compare").health(graph)
    # every link carries one signal (beta_j or y_q) per step from its source's node to its reader's
    links = np.flatnonzero(kind_is(graph.kind, "joins_nodes", True))
    src = graph.source[links].astype(np.int64)
    from_node = np.where(graph.role[links] == Role.Y_LINK, maps.measurement.sensor_node[np.minimum(
        src, maps.measurement.n_sensors - 1)], maps.plant.state_node[np.minimum(src, maps.plant.n_states - 1)])
    reader = graph.node[links].astype(np.int64)
    cross = from_node != reader
    pairs = from_node[cross] * graph.n_nodes + reader[cross]
    gains = kind_is(graph.kind, "value", ValueKind.GAIN) & np.isin(
        graph.role, (Role.R_GAIN, Role.M_GAIN, Role.N_GAIN, Role.L_GAIN))
    h2, note = _loop_h2(compiled, health)
    ifp = int(realized["predictive"]) + int(realized["communicative"])
    return {
        "realization": OUTPUT_FEEDBACK, "feedback": "output", "forward": int(realized["forward"]),
        "predictive_ifp": int(realized["predictive"]), "communicative_ifp": int(realized["communicative"]),
        "sensor_sharing_links": int(realized["sensor_sharing"]), "memory_cells": int(mem.total_cells),
        "link_elements": int(mem.link_elements), "signals_per_step": int(np.count_nonzero(cross)),
        "max_signals_per_link": int(np.unique(pairs, return_counts=True)[1].max()) if pairs.size else 0,
        "multiply_adds": int(np.count_nonzero(gains)),
        "spectral_radius": None if health.spectral_radius is None or math.isnan(health.spectral_radius)
        else float(health.spectral_radius), "spectral_radius_text": _radius_text(health),
        "stable": health.stable, "implemented_h2": h2, "designed_h2": float(maps.h2_cost),
        "cost_ratio": h2 / maps.h2_cost if maps.h2_cost > 0 else math.nan,
        "ifp_over_forward": ifp > int(realized["forward"]), "note": note,
    }, health


def compare_maps(maps, tol: float | None = None, realizations=None) -> Comparison:
    """The comparison of already synthesized maps (ClosedLoopMaps), each realization compiled with
    `tol` (None: the compiler's default); `realizations`: Realization members (None: all the method has)."""
    from mesocircuit.analysis import analyze
    from mesocircuit.analysis.health import numerical_health
    from mesocircuit.analysis.report import sensor_sharing
    from mesocircuit.realizations.compile import DEFAULT_TOL, compile_maps
    from mesocircuit.core.methods import DEFAULT_REALIZATION, SLS_REALIZATIONS, Method

    method = Method(maps.method)
    chosen = realizations if realizations is not None else (
        SLS_REALIZATIONS if method == Method.SLS else (DEFAULT_REALIZATION[method],))
    tol = DEFAULT_TOL if tol is None else tol
    rows, refused, h2_runs, healths, by_name = [], {}, {}, {}, {}
    for real in chosen:
        try:
            compiled = compile_maps(maps, tol=tol, realization=real)
        except InputError as exc:
            refused[real.value] = str(exc)
            continue
        graph = compiled.graph
        report = analyze(graph, maps, realization=False)
        pw, mem = report.pathways, report.memory
        # the loop depends only on the realization's rule and its gains: patch, wires and broadcast share it
        key = _loop_key(graph)
        if key not in healths:
            healths[key] = numerical_health(graph, maps)
        health = by_name[real.value] = healths[key]
        h2, note = _implemented_h2(compiled, health, h2_runs, key)
        realized = pw.realized
        rows.append({
            "realization": real.value, "feedback": "state", "forward": int(realized["forward"]),
            "predictive_ifp": int(realized["predictive_ifp"]), "communicative_ifp": int(realized["communicative_ifp"]),
            "sensor_sharing_links": sensor_sharing(pw, "realized"), "memory_cells": int(mem.cells_total),
            "link_elements": int(mem.link_elements), "signals_per_step": int(mem.signals_per_step),
            "max_signals_per_link": int(mem.max_signals_per_link), "multiply_adds": _multiply_adds(graph),
            "spectral_radius": None if health.spectral_radius is None or math.isnan(health.spectral_radius)
            else float(health.spectral_radius), "spectral_radius_text": _radius_text(health),
            "stable": health.stable, "implemented_h2": h2, "designed_h2": float(maps.h2_cost),
            "cost_ratio": h2 / maps.h2_cost if maps.h2_cost > 0 else math.nan,
            "ifp_over_forward": int(realized["predictive_ifp"]) + int(realized["communicative_ifp"])
            > int(realized["forward"]),
            "note": note,
        })
    return Comparison(rows=tuple(rows), refused=refused, plant=maps.plant.name, problem=_problem_text(maps.problem),
                      designed_h2=float(maps.h2_cost), extras={"health": by_name})


def _problem_text(p) -> str:
    """The design's parameters in the report's words (method, T, d, c, a, s, FIR)."""
    from mesocircuit.core.methods import Method

    if Method(p.method) == Method.LQR:
        return f"lqr (T = {p.T} listed)"
    loc = "none" if p.locality is None else p.locality
    c = "inf" if p.comm_speed is None else f"{p.comm_speed:g}"
    parts = [str(p.method), f"T = {p.T}", f"d = {loc}", f"c = {c}", f"a = {p.act_delay}"]
    if p.sense_delay:
        parts.append(f"s = {p.sense_delay}")
    parts.append("FIR" if p.fir else "truncated")
    return ", ".join(parts)


def _multiply_adds(graph) -> int:
    """Multiply-adds per step: one per gain block (each gain multiplies one signal and adds it into its
    summer); delays and links only move values."""
    import numpy as np

    from mesocircuit.graph.kinds import ValueKind, kind_is

    return int(np.count_nonzero(kind_is(graph.kind, "value", ValueKind.GAIN)))


def _radius_text(health) -> str:
    """The radius with only its certain digits (analysis/health.radius_text, as compile prints it)."""
    from mesocircuit.analysis.health import radius_text

    return radius_text(health.spectral_radius, *health.bounds, health.exact)


def implemented_h2_of(compiled, health=None) -> float | None:
    """H2 of plant + compiled graph over an infinite horizon (what `ablate` calls the intact cost), for any
    realization of an SLS design; None when the implemented loop is not internally stable or undecided
    (`health`, when given, says so first). A realization whose loop closes through psi (psi_form) is summed
    by experiments/loop.implemented_h2; the others (the plant model, output feedback) from their decaying
    impulse responses (the realization's impulse_sources), as compare sums them."""
    if health is not None and health.stable is False:
        return None
    from mesocircuit.realizations import realization_of_graph

    if realization_of_graph(compiled.graph, "the implemented H2").psi_form:
        from mesocircuit.experiments.loop import implemented_h2

        return implemented_h2(compiled.graph, compiled.maps)
    from mesocircuit.analysis.health import numerical_health

    health = numerical_health(compiled.graph, compiled.maps) if health is None else health
    h2, _ = _implemented_h2(compiled, health, {}, _loop_key(compiled.graph))
    return h2 if math.isfinite(h2) else None


def _canonical_gains(graph):
    """The realization's gains read back from the graph, in one order (matrix, k, row, col) whatever
    order its blocks were built in."""
    import numpy as np

    from mesocircuit.realizations import realization_of_graph

    real = realization_of_graph(graph, "compare")
    g = real.read_gains(graph)
    return real, g.subset(np.lexsort((g.col, g.row, g.k, g.matrix)))


def _loop_key(graph) -> tuple:
    """What the implemented loop depends on: the realization's loop rules (response, health) and its
    gains; equal keys, equal loops."""
    real, g = _canonical_gains(graph)
    return (type(real).response, type(real).health, g.matrix.tobytes(), g.k.tobytes(), g.row.tobytes(),
            g.col.tobytes(), g.value.tobytes())


def _implemented_h2(compiled, health, runs: dict, key: tuple) -> tuple[float, str | None]:
    """(implemented H2, note): the weighted impulse responses of the implemented loop summed until they
    decay; inf where the loop is unstable, NaN where stability is undecided. `runs` caches by `key`
    (_loop_key): realizations with the same loop share one run."""
    from mesocircuit.synthesis.solve import weight_matrices

    early = _h2_undecided(health)
    if early is not None:
        return early
    graph, maps = compiled.graph, compiled.maps
    real, gains = _canonical_gains(graph)
    if key in runs:
        return runs[key]
    plant = maps.plant
    Q, Ru = weight_matrices(plant, maps.problem)
    T = maps.horizon
    steps = _h2_steps(health, T)
    runs[key] = _summed_h2(real.impulse_sources(maps, gains, T, steps), Q, Ru, T, steps, health)
    return runs[key]


def _loop_h2(compiled, health) -> tuple[float, str | None]:
    """(implemented H2, note) of a compiled controller with its plant, its gains in the order the graph holds
    them: the realization's impulse_sources (output feedback: unit impulses in w weighted sigma_w^2 and in v
    weighted sigma_v^2) run until they decay; inf where the loop is unstable, NaN where undecided (as
    _implemented_h2)."""
    from mesocircuit.realizations import realization_of_graph
    from mesocircuit.synthesis.solve import weight_matrices

    early = _h2_undecided(health)
    if early is not None:
        return early
    graph, maps = compiled.graph, compiled.maps
    real = realization_of_graph(graph, "compare")
    gains = real.read_gains(graph)
    plant, T = maps.plant, maps.horizon
    Q, Ru = weight_matrices(plant, maps.problem)
    steps = _h2_steps(health, T)
    return _summed_h2(real.impulse_sources(maps, gains, T, steps), Q, Ru, T, steps, health)


def _h2_undecided(health):
    """(inf, None) for an unstable loop, (NaN, note) where its radius is unknown or >= 1, else None."""
    if health.stable is False:
        return math.inf, None
    rho = health.spectral_radius
    if rho is None or not math.isfinite(rho) or rho >= 1:
        return math.nan, "stability undecided: implemented H2 not computed"
    return None


def _h2_steps(health, T: int) -> int:
    """Steps to sum: past T until rho^(2k) is below H2_TAIL (at most H2_MAX_EXTRA_STEPS more)."""
    rho = float(health.spectral_radius)
    extra = H2_MAX_EXTRA_STEPS if rho >= 1 else min(H2_MAX_EXTRA_STEPS,
                                                     int(math.ceil(math.log(H2_TAIL) / (2 * math.log(max(rho, 1e-3)))))
                                                     + 5)
    return T + extra


def _summed_h2(sources, Q, Ru, T: int, steps: int, health) -> tuple[float, str | None]:
    """(sum over `sources` (weight, response generator) of weight * sum_k x'Qx + u'R_u u, note)."""
    undecided = None
    if health.stable is None:   # the bracket contains 1: sum the responses anyway, and say so
        undecided = (f"stability undecided (radius in [{health.bounds[0]:.4f}, {health.bounds[1]:.4f}]); implemented "
                     f"H2 summed from the responses as if the radius were {float(health.spectral_radius):.4f}")
    total, tail = 0.0, 0.0
    last = max(steps - 5, T + 1)
    for weight, responses in sources:
        for _, _, X, U in responses:
            for k in range(steps + 1):
                part = weight * (_weighted(X[k], Q) + _weighted(U[k], Ru))
                total += part
                if k >= last:
                    tail += part
    note = None
    if total > 0 and tail > 1e-6 * total:
        note = (f"the impulse responses had not decayed after {steps} steps (last 5 steps hold {tail / total:.1e} "
                f"of the sum): implemented H2 is a lower bound")
    if undecided:
        note = undecided if note is None else f"{undecided}; {note}"
    return float(total), note


def _weighted(rows, W) -> float:
    """sum over impulses of v^T W v for the rows v of `rows` (CSR, one row per impulse)."""
    if rows.nnz == 0:
        return 0.0
    return float((rows @ W).multiply(rows).sum())


def _num(v):
    """JSON-safe, as the report writes numbers: numpy scalars as Python ones, a non-finite float as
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


# ------------------------------------------------------------------ command line

def add_parser(sub, add_problem_flags) -> None:
    c = sub.add_parser("compare", help="every realization of one design side by side: pathways, memory, "
                                       "communication, stability and cost (--feedback output adds the "
                                       "output-feedback circuit of the same plant)")
    add_problem_flags(c, "compare")
    c.add_argument("--json", help="write the comparison as JSON here (schema mesocircuit.compare/1)")
    c.add_argument("--csv", help="write the rows as CSV here")
    c.add_argument("--figure", help="draw grouped bars (memory and communication per realization) to this "
                                    "file (.png, .svg or .pdf)")


def cmd_compare(args) -> int:
    from mesocircuit.io.atomic import atomic_write_all, check_output_path, refuse_inputs
    from mesocircuit.core.display import display_path
    from mesocircuit.io.outputs import run_inputs
    from mesocircuit.spec.flags import spec_from_args

    spec = spec_from_args(args, "compare", args.spec)
    outputs = {flag: Path(getattr(args, flag)) for flag in ("json", "csv", "figure") if getattr(args, flag)}
    for flag, path in outputs.items():
        check_output_path(path, what=f"--{flag}")
    if "figure" in outputs and outputs["figure"].suffix.lower() not in (".png", ".svg", ".pdf"):
        raise InputError(f"--figure {display_path(outputs['figure'])}: give a .png, .svg or .pdf file")
    if len({p.resolve() for p in outputs.values()}) != len(outputs):
        raise InputError("--json, --csv and --figure must name different files")
    refuse_inputs({f"--{k}": p for k, p in outputs.items()}, run_inputs(spec))
    result = compare(spec)
    payloads = {}
    if "json" in outputs:
        payloads[outputs["json"]] = result.to_json().encode()
    if "csv" in outputs:
        payloads[outputs["csv"]] = result.to_csv().encode()
    if "figure" in outputs:
        from mesocircuit.figures.render import render as _render

        payloads[outputs["figure"]] = _render(result.figure(), outputs["figure"].suffix.lower()[1:], 150)
    atomic_write_all(payloads)
    print(result.table())
    for path in payloads:
        print(f"  wrote      {display_path(path)}")
    return 0
