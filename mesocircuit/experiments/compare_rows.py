"""One row of `compare` per realization of one set of maps: each compiled with the same tolerance and
measured the same way (its circuit's counts, the health of the loop it implements, its implemented H2
against the designed one). A realization whose circuit is counted its own way (output feedback:
experiments/compare_outfb.py) registers its counts as the consumer "experiments.compare_counts", and
the WARNING of its unstable row as "experiments.compare_warning" (realizations/base.py register_hook);
compare asks hook_for, never the realization's name."""

from __future__ import annotations

import math

from mesocircuit.core.errors import InputError

__all__ = ["measure_realizations", "state_feedback_counts", "multiply_adds", "COUNTS_HOOK", "WARNING_HOOK"]

# the consumers under which a realization registers its own circuit counts and the WARNING of its unstable
# row (realizations/base.py register_hook; compare.py asks the second)
COUNTS_HOOK = "experiments.compare_counts"
WARNING_HOOK = "experiments.compare_warning"


def measure_realizations(maps, tol: float, realizations) -> tuple[list, dict, dict]:
    """(rows, refused, health by realization name) of `maps` compiled with `tol` as each of `realizations`
    (Realization members): a realization the maps cannot have is refused with the reason instead of a row."""
    from mesocircuit.analysis.health import numerical_health
    from mesocircuit.experiments.impulse_h2 import implemented_h2_run, loop_key
    from mesocircuit.realizations.base import hook_for
    from mesocircuit.realizations.compile import compile_maps

    rows, refused, h2_runs, healths, by_name = [], {}, {}, {}, {}
    for real in realizations:
        try:
            compiled = compile_maps(maps, tol=tol, realization=real)
        except InputError as exc:
            refused[real.value] = str(exc)
            continue
        graph = compiled.graph
        counts = hook_for(graph, COUNTS_HOOK, state_feedback_counts)(compiled)
        # the loop depends only on the realization's rule and its gains: patch, wires and broadcast share it
        key = loop_key(graph)
        if key not in healths:
            healths[key] = numerical_health(graph)   # from the graph's gains, by the realization it records
        health = by_name[real.value] = healths[key]
        h2, note = implemented_h2_run(compiled, health, h2_runs, key)
        rows.append({
            "realization": real.value, **counts,
            "spectral_radius": None if health.spectral_radius is None or math.isnan(health.spectral_radius)
            else float(health.spectral_radius), "spectral_radius_text": _radius_text(health),
            "stable": health.stable, "implemented_h2": h2, "designed_h2": float(maps.h2_cost),
            "cost_ratio": h2 / maps.h2_cost if maps.h2_cost > 0 else math.nan,
            "ifp_over_forward": counts["predictive_ifp"] + counts["communicative_ifp"] > counts["forward"],
            "note": note,
        })
    return rows, refused, by_name


def state_feedback_counts(compiled) -> dict:
    """The counts of a state-feedback circuit (the passes every compiled graph goes through: analysis/):
    `feedback` "state", its realized pathways, memory, signals sent and multiply-adds per step."""
    from mesocircuit.analysis import analyze
    from mesocircuit.analysis.report import sensor_sharing

    graph = compiled.graph
    report = analyze(graph, compiled.maps, realization_check=False)
    pw, mem = report.pathways, report.memory
    realized = pw.realized
    return {
        "feedback": "state", "forward": int(realized["forward"]),
        "predictive_ifp": int(realized["predictive_ifp"]), "communicative_ifp": int(realized["communicative_ifp"]),
        "sensor_sharing_links": sensor_sharing(pw, "realized"), "memory_cells": int(mem.cells_total),
        "link_elements": int(mem.link_elements), "signals_per_step": int(mem.signals_per_step),
        "max_signals_per_link": int(mem.max_signals_per_link), "multiply_adds": multiply_adds(graph),
    }


def multiply_adds(graph) -> int:
    """Multiply-adds per step of `graph`: one per gain block (each gain multiplies one signal and adds it
    into its summer); delays and links only move values."""
    import numpy as np

    from mesocircuit.graph.kinds import ValueKind, kind_is

    return int(np.count_nonzero(kind_is(graph.kind, "value", ValueKind.GAIN)))


def _radius_text(health) -> str:
    """The radius with only its certain digits (analysis/health.radius_text, as compile prints it)."""
    from mesocircuit.analysis.health import radius_text

    return radius_text(health.spectral_radius, *health.bounds, health.exact)
