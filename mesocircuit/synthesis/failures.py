"""What a state-feedback solve raises when float64 fails it (a column or the maps left float64, or float64
could not decide a column): NumericalError, no verdict on feasibility, with the advice and the relaxations
checked to work."""

from __future__ import annotations

from mesocircuit.core.errors import NumericalError
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem
from mesocircuit.synthesis.weights import weight_matrices

__all__ = ["numerical_failure"]


def numerical_failure(detail: str, plant: Plant | None = None, problem: SynthesisProblem | None = None,
                      column: int | None = None) -> NumericalError:
    """A column or the maps left float64, or float64 could not decide a column: no verdict on feasibility.
    Rescaling is advised only when the data is badly scaled (scale.scale_trouble); the relaxations offered
    are those re-solved and checked to work (diagnose.numerical_remedies) when the failing column is known."""
    from mesocircuit.synthesis.scale import scale_trouble

    text = f"numerical failure, not an infeasibility: {detail}"
    if plant is None or problem is None:
        return NumericalError(text + "; rescale A, B, Q and R_u to moderate magnitudes, or shorten the horizon")
    Q, Ru = weight_matrices(plant, problem)
    trouble = scale_trouble(plant.A, plant.B, Q, Ru, problem.T)
    if trouble:
        text += (f"; the data is ill-scaled for float64 ({trouble}): rescale A, B, Q and R_u to moderate "
                 f"magnitudes, or shorten the horizon")
    else:
        text += ("; the plant and the weights are well scaled (rescaling would not help): the constraints of this "
                 "problem are nearly dependent in float64")
    tried = ()
    if column is not None and problem.method != Method.LQR:
        from mesocircuit.synthesis.diagnose import numerical_remedies

        tried = numerical_remedies(plant, problem, int(column))
    works = [r for r in tried if r.feasible]
    remedy = ", or ".join(f"{r.label} (checked: solves, {r.detail})" for r in works)
    if tried and not works:
        text += "; no single relaxation that was tried solves it (" + ", ".join(r.label for r in tried[:8]) + ")"
    return NumericalError(text, remedy=remedy, tried=tried)
