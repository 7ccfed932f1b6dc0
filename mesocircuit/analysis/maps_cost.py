"""The report's "cost" entries that closed-loop maps know by themselves (H2, LQR, normalized), for the
views of a compiled controller that has its maps but no run() report (the viewer, a notebook)."""

from __future__ import annotations

from mesocircuit.core.display import json_number

__all__ = ["maps_cost"]


def maps_cost(maps) -> dict:
    """{"h2", "lqr", "normalized"}: the maps' costs as the JSON report holds them (None when not finite)."""
    return {"h2": json_number(maps.h2_cost), "lqr": json_number(maps.lqr_cost),
            "normalized": json_number(maps.normalized_cost)}
