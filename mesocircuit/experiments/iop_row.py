"""The IOP row of `compare` (experiments/compare.py): on an open-loop stable plant, output feedback's other
circuit beside the SLS output-feedback row. The same plant, measurement, weights and horizon, synthesized in the
input-output parametrization (synthesis/outfb/iop.py), compiled through realizations/iop.py and measured with the
same columns (analysis/iop.iop_row_counts): forward paths, the internal feedback of its u lines and Z gains
(predictive IFP), the u links (communicative IFP), the y links (sensor sharing), cells, multiply-adds, the
implemented loop's radius and its implemented H2 over its own designed H2. The closed loop is (to the design's
tolerances) the SLS one where both exist; the circuits differ in what they feed back. An unstable plant gets no
IOP row (refused, with the reason, when the spec asked for parametrization "iop")."""

from __future__ import annotations

import math
from dataclasses import replace

from mesocircuit.analysis.health import radius_text
from mesocircuit.analysis.iop import iop_row_counts
from mesocircuit.realizations.iop import iop_health
from mesocircuit.core.errors import InfeasibleError, InputError
from mesocircuit.realizations.compile import DEFAULT_TOL, compile_maps
from mesocircuit.synthesis.outfb.iop import IOP_MAX_STATES, open_loop_radius, synthesize_iop

__all__ = ["IOP_ROW", "iop_row", "with_iop"]

IOP_ROW = "iop"


def iop_row(maps, tol: float | None, h2_of) -> tuple:
    """(row, HealthReport) of IOPMaps compiled with `tol` (None: the compiler's default); `h2_of(compiled,
    health)`: the implemented H2 (compare.implemented_h2_of; None where the loop is not stable)."""
    compiled = compile_maps(maps, tol=DEFAULT_TOL if tol is None else tol)
    health = iop_health(compiled.graph)
    counts = iop_row_counts(compiled.graph, maps)
    h2 = h2_of(compiled, health)
    h2 = (math.inf if health.stable is False else math.nan) if h2 is None else float(h2)
    rho = health.spectral_radius
    row = {"realization": IOP_ROW, "feedback": "output", **counts,
           "spectral_radius": None if rho is None or math.isnan(rho) else float(rho),
           "spectral_radius_text": radius_text(rho, *health.bounds, health.exact), "stable": health.stable,
           "implemented_h2": h2, "designed_h2": float(maps.h2_cost),
           "cost_ratio": h2 / maps.h2_cost if maps.h2_cost > 0 else math.nan,
           "ifp_over_forward": counts["predictive_ifp"] + counts["communicative_ifp"] > counts["forward"],
           "note": f"IOP on {maps.taps} plant taps (first dropped tap norm {maps.tail:.2g})"}
    return row, health


def with_iop(result, spec, meas, h2_of):
    """`result` (a Comparison) with the IOP row of the spec's plant and measurement `meas` appended when the plant
    is open-loop stable; refused with the reason where the IOP cannot be built (an unstable plant only when the
    spec asked for parametrization "iop")."""
    asked = spec.values.get("synthesis.parametrization") == "iop"
    try:
        if not asked and (spec.plant.n_states > IOP_MAX_STATES or open_loop_radius(spec.plant) >= 1.0):
            return result   # no IOP exists (or none this dense solver builds): the table stays as it was
        maps = synthesize_iop(spec.plant, spec.problem, meas)
    except (InputError, InfeasibleError) as exc:
        return replace(result, refused={**result.refused, IOP_ROW: str(exc).splitlines()[0]})
    row, health = iop_row(maps, spec.compile_tol, h2_of)
    extras = dict(result.extras)
    extras["health"] = {**extras.get("health", {}), IOP_ROW: health}
    return replace(result, rows=tuple(result.rows) + (row,), extras=extras)
