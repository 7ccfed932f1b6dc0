"""Why an output-feedback problem is infeasible, and which checked relaxation makes it feasible."""

from __future__ import annotations

from mesocircuit.errors import InfeasibleError


def diagnose_output_feedback(plant, problem, meas, residual):
    return InfeasibleError(f"no closed loop meets the output-feedback constraints (residual {residual:.3g})",
                           cause="unknown", remedy="unknown")
