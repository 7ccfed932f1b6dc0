"""How the synthesis layer's objects show themselves: the one-line reprs of Plant, SynthesisProblem and
ClosedLoopMaps and the HTML tables of Plant and ClosedLoopMaps (the classes' __repr__ and _repr_html_
call these)."""

from __future__ import annotations

import dataclasses

from mesocircuit.core.display import html_table, one_line, short_nodes, short_number

__all__ = ["plant_repr", "plant_html", "problem_repr", "maps_repr", "maps_html", "outfb_maps_repr"]


def plant_repr(plant) -> str:
    """A Plant in one line: its name and sizes, the actuated nodes, the nonzeros of A."""
    return one_line("Plant", [repr(plant.name), f"{plant.n_nodes} nodes", f"{plant.n_states} states",
                              f"{plant.n_inputs} actuators at nodes {short_nodes(plant.actuated_nodes)}",
                              f"{int(plant.A.nnz)} nonzeros in A"])


def plant_html(plant) -> str:
    """A Plant as a notebook table: sizes, actuated nodes, nonzeros, topology edges."""
    rows = [("nodes / states / actuators", f"{plant.n_nodes} / {plant.n_states} / {plant.n_inputs}"),
            ("actuated nodes (0-based)", short_nodes(plant.actuated_nodes, 16)),
            ("nonzeros in A / B", f"{int(plant.A.nnz)} / {int(plant.B.nnz)}"),
            ("topology edges", plant.topology.number_of_edges())]
    return html_table(f"Plant {plant.name}", rows)


def problem_repr(problem) -> str:
    """The method and horizon, then every field that differs from its default (the defaults are
    SynthesisProblem's own, so this stays true when fields are added)."""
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
    """ClosedLoopMaps in one line: method, plant, sizes, horizon, costs, solver and status."""
    plant = maps.plant
    return one_line("ClosedLoopMaps", [
        maps.method, repr(plant.name), f"n={maps.n_states}", f"m={maps.n_inputs}", f"T={maps.horizon}",
        f"H2 {short_number(maps.h2_cost)}", f"normalized {short_number(maps.normalized_cost)}",
        f"solver {maps.solver or 'n/a'}", maps.status])


def maps_html(maps) -> str:
    """ClosedLoopMaps as a notebook table: costs, solver, truncation residual and notes."""
    plant = maps.plant
    rows = [("method", maps.method), ("plant", f"{plant.name}: {maps.n_states} states, {maps.n_inputs} actuators"),
            ("horizon T", maps.horizon), ("H2 (designed maps, k = 0..T)", short_number(maps.h2_cost)),
            ("LQR", short_number(maps.lqr_cost)), ("normalized", short_number(maps.normalized_cost)),
            ("solver", f"{maps.solver or 'n/a'} ({maps.status})")]
    residual = getattr(maps, "residual_norm", None)
    if residual is not None:
        rows.append(("truncation residual ||Delta_T||_F", short_number(residual, ".2e")))
    rows += [("note", note) for note in getattr(maps, "notes", ())]
    return html_table(f"ClosedLoopMaps ({maps.method}, {plant.name})", rows)


def outfb_maps_repr(maps) -> str:
    """Output-feedback maps (OutputFeedbackMaps, IOPMaps) in one line: the type, plant, sizes (p sensors),
    horizon, the IOP's taps, costs, solver and status (the dataclass default printed every map: 28 KB)."""
    plant, meas = maps.plant, maps.measurement
    taps = getattr(maps, "taps", None)
    normalized = getattr(maps, "normalized_cost", None)
    return one_line(type(maps).__name__, [
        repr(plant.name), f"n={plant.n_states}", f"m={plant.n_inputs}", f"p={meas.n_sensors}", f"T={maps.horizon}",
        None if taps is None else f"taps={taps}", f"H2 {short_number(maps.h2_cost)}",
        None if normalized is None else f"normalized {short_number(normalized)}",
        f"solver {getattr(maps, 'solver', None) or 'n/a'}", getattr(maps, "status", None)])

