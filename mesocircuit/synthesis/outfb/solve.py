"""Output-feedback SLS synthesis (conventions section 9), the entry point: the checks of plant, problem and
measurement, then either one design with the given sensors (outfb/design.py) or sensor selection
(outfb/sensors.py: a penalized stage, the kept sensors, the design re-solved with them)."""

from __future__ import annotations

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.objectives import couples_columns, objective_name
from mesocircuit.synthesis.outfb.design import design_output_feedback
from mesocircuit.synthesis.outfb.dispatch import OUTFB_SOLVERS
from mesocircuit.synthesis.outfb.maps import OutputFeedbackMaps
from mesocircuit.synthesis.outfb.measurement import Measurement
from mesocircuit.synthesis.outfb.sensors import synthesize_sensor_rfd
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["synthesize_output_feedback"]


def synthesize_output_feedback(plant: Plant, problem: SynthesisProblem, meas: Measurement,
                               solver: str = "auto", reference: bool | None = None,
                               quiet: bool = True) -> OutputFeedbackMaps:
    """Solve section 9's output-feedback problem. `solver`: "sparse" (the assembled QP, one supernodal
    sparse LDL' in Clarabel: exact), "kkt" (the same QP by the proximal method of multipliers on one
    qdldl factorization: exact, slower), "cvxpy" (an independent dense Clarabel formulation, small
    plants), "admm" (consensus ADMM over column-wise and row-wise local problems, outfb_admm: iterated
    to outfb_admm.ADMM_TOL relative residuals; its ADMMReport in `convergence`) or "auto" (the ADMM above
    ADMM_MIN_VARS unknowns with local problems of at most ADMM_MAX_LOCAL unknowns per column, at least
    half of them shared, e.g. a homogeneous ring, or above ADMM_EXACT_MAX_VARS unknowns whatever their
    sharing; else, or when it does not converge, "sparse"). Whatever the solver, "infeasible" is one
    verdict, the exact sparse solve's (solve_assembled), which the infeasibility diagnosis shares.
    `reference`: compute the centralized optimal cost that normalizes the H2 cost (with the controller's
    information: y(0..t-s) under a sensing delay s; outfb_reference) (None: through the
    Fourier decomposition when plant and sensors are translation invariant, else densely up to
    AUTO_DENSE_LIMIT states). `quiet` False: the ADMM's iterations, residual and time left on stderr
    (mesocircuit/core/progress.py). Raises InputError, InfeasibleError (with a checked diagnosis) or
    SolverError."""
    if not isinstance(plant, Plant):
        raise InputError(f"synthesize_output_feedback needs a Plant, got {type(plant).__name__}")
    if not isinstance(problem, SynthesisProblem):
        raise InputError(f"synthesize_output_feedback needs a SynthesisProblem, got {type(problem).__name__}")
    if not isinstance(meas, Measurement):
        raise InputError(f"synthesize_output_feedback needs a Measurement, got {type(meas).__name__}")
    if problem.method != Method.SLS:
        raise InputError(f"output feedback is synthesized by SLS; method '{problem.method}' has no output-feedback "
                         f"form here (use method 'sls')")
    if couples_columns(problem):  # synthesis/objectives.py: state feedback only (as SLSpy's)
        raise InputError(f"objective {objective_name(problem)!r} is for state feedback; output feedback minimizes "
                         f"H2: use objective \"h2\" with l1_weight 0")
    if solver not in OUTFB_SOLVERS:
        raise InputError(f"output-feedback solver '{solver}' is unknown; choose one of {', '.join(OUTFB_SOLVERS)}")
    meas.check(plant)
    if problem.rfd_sensors is not None:   # sensor selection: penalized stage, kept sensors, re-solve (rfd_sensors.py)
        return synthesize_sensor_rfd(plant, problem, meas, solver=solver, reference=reference, quiet=quiet)
    return design_output_feedback(plant, problem, meas, solver=solver, reference=reference, quiet=quiet)
