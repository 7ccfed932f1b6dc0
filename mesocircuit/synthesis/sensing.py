"""Infeasibility caused by the sensing delay s (DESIGN.md section 3): when a column has no solution
with s but has one with s = 0, the sensing delay is what made it infeasible, and the message says so
(the actuators see the disturbance too late to stop it within the locality region)."""

from __future__ import annotations

import numpy as np

from mesocircuit.errors import InfeasibleError
from mesocircuit.synthesis.plant import Plant, hop_table
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["sensing_delay_infeasibility"]


def sensing_delay_infeasibility(plant: Plant, problem: SynthesisProblem, column: int) -> InfeasibleError | None:
    """An InfeasibleError blaming the sensing delay when column `column` is feasible at s = 0 (one
    local KKT solve), else None (the cause lies elsewhere)."""
    if problem.sense_delay == 0 or problem.method == "lqr":
        return None
    from mesocircuit.synthesis.columns import ColumnContext, ColumnInfeasible, assemble_column, solve_column_kkt
    from mesocircuit.synthesis.solve import weight_matrices

    relaxed = problem.replace(sense_delay=0)
    radius = relaxed.radius(np.arange(relaxed.T + 1))
    rmax = radius.max()
    hops = hop_table(plant.topology, rmax if np.isfinite(rmax) else None)
    Q, Ru = weight_matrices(plant, relaxed)
    ctx = ColumnContext.build(plant, relaxed, hops, Q, Ru)
    try:
        solve_column_kkt(assemble_column(ctx, int(column)))
    except ColumnInfeasible:
        return None
    s, node = problem.sense_delay, int(plant.state_node[column])
    d = "none" if problem.locality is None else problem.locality
    first = s + (0 if problem.method == "mdesign" else 1)
    return InfeasibleError(
        f"the sensing delay s = {s} makes the problem infeasible: no closed loop meets it for a disturbance at "
        f"state {column} (node {node}), although one exists with s = 0",
        cause=f"with sensing delay s = {s} an actuator can act on a disturbance only from M({first}) on (later "
              f"across links), and by then the disturbance has spread beyond the locality d = {d} "
              f"(comm_speed {problem.comm_speed or 'inf'}, act_delay {problem.act_delay}) around node {node}",
        remedy=f"lower the sensing delay (--sense-delay {s - 1}), widen the locality (d = "
               f"{problem.locality + s if problem.locality is not None else 'none'}), or actuate more nodes near "
               f"node {node}",
    )
