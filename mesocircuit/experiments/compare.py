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

This module owns the comparison: what is compared and the rows it adds (the synthesized and refined
controllers, output feedback: compare_outfb.py, the warnings of unstable loops). Each row is measured by
compare_rows.py, its implemented H2 by impulse_h2.py; the result, its table, JSON, CSV and figure are
comparison.py's; the command line is compare_command.py's.
"""


from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from mesocircuit.core.errors import InputError
from mesocircuit.experiments.compare_rows import WARNING_HOOK
from mesocircuit.experiments.comparison import OUTPUT_FEEDBACK, Comparison

__all__ = ["compare", "compare_maps"]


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
    from mesocircuit.core.methods import DEFAULT_REALIZATION, SLS_REALIZATIONS, Method
    from mesocircuit.realizations.base import realization_for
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
            chosen = tuple(realization_for(method, r).name for r in realizations)   # a plugin's too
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
        from mesocircuit.experiments.compare_outfb import with_output_feedback

        result, meas = with_output_feedback(result, spec)
        from mesocircuit.experiments.impulse_h2 import implemented_h2_of
        from mesocircuit.experiments.iop_row import with_iop   # an open-loop stable plant: the IOP's circuit too

        result = with_iop(result, spec, meas, implemented_h2_of)
    return _with_warnings(result, spec, meas)


def _with_warnings(result: Comparison, spec, meas) -> Comparison:
    """`result` with a WARNING per unstable row, as compile gives it, from the row's realization
    (its WARNING_HOOK where it registers one, as output feedback does; else _state_feedback_warning)."""
    from mesocircuit.realizations.base import hook_for

    warnings, shared = {}, {"rows": {r["realization"]: r for r in result.rows}}
    for r in result.rows:
        if r["stable"] is not False:
            continue
        name, health = r["realization"], result.extras.get("health", {}).get(r["realization"])
        if health is None:
            continue
        real = result.extras.get("realization", {}).get(name)
        warn = _state_feedback_warning if real is None else hook_for(real, WARNING_HOOK, _state_feedback_warning)
        warnings[name] = warn(spec, health, meas, shared)
    if not warnings:
        return result
    return replace(result, warnings=warnings)


def _state_feedback_warning(spec, health, meas, shared: dict) -> dict:
    """The WARNING of an unstable state-feedback row: the loops of the SLS recursion (patch, wires, broadcast
    share one design, so one set of remedies, re-solved and checked once: experiments/stability.py, kept in
    `shared`); a loop that keeps the plant's modes (plant-model) is structural, checked by the table itself
    (the patch row's verdict)."""
    from mesocircuit.experiments.stability import checked_warning, stability_advice

    if health.delta_radius is None:   # a loop that keeps the plant's modes (plant-model)
        patch = shared["rows"].get("patch")
        verdict = "stable" if patch is not None and patch["stable"] else "not stable either: see its remedies"
        checked = "" if patch is None else f" (checked: the patch row here is {verdict})"
        return {"warning": health.warning + checked}
    if "advice" not in shared:
        shared["advice"] = stability_advice(spec)
    return checked_warning(spec, health, advice=shared["advice"])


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
    for field in ("health", "realization"):   # the refined rows' health and realization, under their names
        if field in extra.extras:
            extras[field] = {**result.extras.get(field, {}),
                             **{f"{name}, refined Tc={order}": v for name, v in extra.extras[field].items()}}
    return replace(result, rows=tuple(rows), refused=refused, extras=extras)


def compare_maps(maps, tol: float | None = None, realizations=None) -> Comparison:
    """The comparison of already synthesized maps (ClosedLoopMaps), each realization compiled with
    `tol` (None: the compiler's default); `realizations`: Realization members (None: all the method has)."""
    from mesocircuit.core.methods import DEFAULT_REALIZATION, SLS_REALIZATIONS, Method
    from mesocircuit.experiments.compare_rows import measure_realizations
    from mesocircuit.realizations.compile import DEFAULT_TOL

    method = Method(maps.method)
    chosen = realizations if realizations is not None else (
        SLS_REALIZATIONS if method == Method.SLS else (DEFAULT_REALIZATION[method],))
    rows, refused, by_name = measure_realizations(maps, DEFAULT_TOL if tol is None else tol, chosen)
    return Comparison(rows=tuple(rows), refused=refused, plant=maps.plant.name, problem=_problem_text(maps.problem),
                      designed_h2=float(maps.h2_cost),
                      extras={"health": by_name, "realization": {r.value: r for r in chosen if r.value in by_name}})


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
