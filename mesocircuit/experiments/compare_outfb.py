"""Output feedback in `compare` (conventions section 9): the output-feedback design of the spec's plant and
constraints, synthesized and measured as one more row (or refused, with the reason), and the counts of
its circuit at the state-feedback rows' granularity, registered for compare_rows.py to ask (the
consumer "experiments.compare_counts")."""

from __future__ import annotations

from mesocircuit.experiments.comparison import OUTPUT_FEEDBACK, Comparison

__all__ = ["with_output_feedback", "output_feedback_row", "output_feedback_counts", "output_feedback_warning"]


def with_output_feedback(result: Comparison, spec) -> tuple:
    """(`result` with the output-feedback row of the spec's plant and constraints appended, or refused with
    the reason where no such design exists; the Measurement it was designed for)."""
    from mesocircuit.core.errors import InfeasibleError
    from mesocircuit.spec.controller import output_feedback_measurement
    from mesocircuit.synthesis.outfb import synthesize_output_feedback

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
        row, health = _measured(maps, spec.compile_tol)
        rows.append(row)
        info.update(designed_h2=float(maps.h2_cost), normalized_cost=maps.normalized_cost)
        extras["health"] = {**extras.get("health", {}), OUTPUT_FEEDBACK: health}
        extras["realization"] = {**extras.get("realization", {}), OUTPUT_FEEDBACK: OUTPUT_FEEDBACK}
        if health.stable is False:
            from mesocircuit.experiments.stability import NOT_MEANINGFUL

            info.update(normalized_meaningful=False, normalized_note=NOT_MEANINGFUL)
    return Comparison(rows=tuple(rows), refused=refused, plant=result.plant, problem=result.problem,
                      designed_h2=result.designed_h2, extras=extras, output_feedback=info), meas


def output_feedback_row(maps, tol: float | None = None) -> dict:
    """The comparison row of output-feedback maps (OutputFeedbackMaps), compiled with `tol` (None: the
    compiler's default): the columns of ROW_KEYS measured on the section 9 circuit (compare.py's docstring)."""
    return _measured(maps, tol)[0]


def _measured(maps, tol: float | None) -> tuple:
    """(the row of `maps` compiled with `tol` as their output-feedback realization, the loop's HealthReport),
    measured as every row is (compare_rows.measure_realizations)."""
    from mesocircuit.core.methods import Realization
    from mesocircuit.experiments.compare_rows import measure_realizations
    from mesocircuit.realizations.compile import DEFAULT_TOL

    rows, refused, health = measure_realizations(maps, DEFAULT_TOL if tol is None else tol,
                                                 (Realization.OUTPUT_FEEDBACK,))
    if refused:   # compile refuses these maps: the error compile_maps gave
        from mesocircuit.core.errors import InputError

        raise InputError(refused[OUTPUT_FEEDBACK])
    return rows[0], health[OUTPUT_FEEDBACK]


def output_feedback_counts(compiled) -> dict:
    """The counts of a compiled output-feedback circuit, at the granularity of the state-feedback rows: its
    pathways (analysis/outfb.py; `sensor_sharing_links` = ordered node pairs where a node reads another node's
    measurement y), memory (beta and y cells), the links carrying beta and y (one signal each per step) and
    its multiply-adds (R, M, N, L gains; the plant's C is not the controller's)."""
    import numpy as np

    from mesocircuit.analysis.outfb import outfb_memory, outfb_pathways
    from mesocircuit.graph.ir import Role
    from mesocircuit.graph.kinds import ValueKind, kind_is

    graph, maps = compiled.graph, compiled.maps
    realized = outfb_pathways(graph, maps).realized
    mem = outfb_memory(graph)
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
    return {
        "feedback": "output", "forward": int(realized["forward"]),
        "predictive_ifp": int(realized["predictive"]), "communicative_ifp": int(realized["communicative"]),
        "sensor_sharing_links": int(realized["sensor_sharing"]), "memory_cells": int(mem.total_cells),
        "link_elements": int(mem.link_elements), "signals_per_step": int(np.count_nonzero(cross)),
        "max_signals_per_link": int(np.unique(pairs, return_counts=True)[1].max()) if pairs.size else 0,
        "multiply_adds": int(np.count_nonzero(gains)),
    }


def output_feedback_warning(spec, health, meas, shared: dict) -> dict:
    """The WARNING of an unstable output-feedback row: its finding, with remedies re-solved and checked for
    the Measurement `meas` (experiments/stability.py)."""
    from mesocircuit.experiments.stability import checked_warning, outfb_finding

    return checked_warning(spec, health, outfb_finding(health), meas=meas)


def _register() -> None:
    from mesocircuit.core.methods import Realization
    from mesocircuit.experiments.compare_rows import COUNTS_HOOK, WARNING_HOOK
    from mesocircuit.realizations.base import register_hook

    register_hook(Realization.OUTPUT_FEEDBACK, COUNTS_HOOK, output_feedback_counts)
    register_hook(Realization.OUTPUT_FEEDBACK, WARNING_HOOK, output_feedback_warning)


_register()
