"""Solving an assembled output-feedback problem by the chosen solver ("auto" picks the consensus ADMM or the
exact sparse KKT), and the one infeasibility verdict every solver shares (conventions section 9): another
solver's "infeasible" stands only when the exact sparse solve fails too. The infeasibility diagnosis
re-solves its relaxations through `feasible`, so its verdicts are compile's."""

from __future__ import annotations

import numpy as np

from mesocircuit.core.errors import SolverError
from mesocircuit.synthesis.outfb.kkt import KKTInfeasible, solve_kkt, solve_sparse
from mesocircuit.synthesis.outfb.measurement import Measurement
from mesocircuit.synthesis.outfb.qp import QPData, assemble, supports
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["OUTFB_SOLVERS", "ADMM_MIN_VARS", "ADMM_MAX_LOCAL", "ADMM_EXACT_MAX_VARS", "solve_assembled",
           "feasible", "confirm_infeasible"]

OUTFB_SOLVERS = ("auto", "admm", "sparse", "kkt", "cvxpy")
# "auto" uses the ADMM (outfb_admm) above this many unknowns, the exact sparse KKT below (and whenever
# the ADMM does not converge: the exact path then solves or diagnoses the problem)
ADMM_MIN_VARS = 20000
# ... and when its local problems are small: unknowns per column (of [R; M] and [N; L]) at most this
# (without locality every column spans the network and one dense local SVD costs more than the whole
# sparse KKT)
ADMM_MAX_LOCAL = 1000
# "auto" leaves plants whose local problems all differ (jittered) to the exact path up to this many unknowns
# (the exact path is faster there: 18 s against 90 s at ring(1000)); above it the exact factor outgrows memory
ADMM_EXACT_MAX_VARS = 1_000_000


def _run_admm(qp: QPData, strict: bool, quiet: bool = True):
    """(z, ADMMReport) from the ADMM, or None when `strict` is off and it did not converge or most local
    problems differ (a jittered plant: the ADMM's slow tail loses to the exact path; the caller then
    takes it). Inconsistent local equations are the problem's infeasibility."""
    from mesocircuit.core.progress import Progress
    from mesocircuit.synthesis.outfb.admm import solve_admm
    from mesocircuit.synthesis.outfb.admm_local import LocalInfeasible, NoSharing

    try:
        with Progress(None, "synthesis", "ADMM iterations", quiet=quiet) as bar:
            z, report = solve_admm(qp, shared_only=not strict and qp.n_vars <= ADMM_EXACT_MAX_VARS, progress=bar)
    except LocalInfeasible as exc:
        raise KKTInfeasible(exc.residual, np.zeros(qp.n_vars)) from None
    except NoSharing:
        return None
    if report.converged:
        return z, report
    if strict:
        cres = float(np.abs(qp.C @ z - qp.b).max(initial=0.0)) / max(1.0, float(np.abs(qp.b).max(initial=0.0)))
        if cres > 1e-6:  # the copies never met: inconsistent row and column equations, if the one verdict agrees
            raise confirm_infeasible(qp, f"the output-feedback ADMM's copies never met (constraint residual "
                                         f"{cres:.2g})")
        raise SolverError(f"the output-feedback ADMM did not converge: {report.summary(timings=True)}; use solver 'sparse' "
                          f"(the exact sparse KKT)", status="not_converged")
    return None


def confirm_infeasible(qp: QPData, claim: str) -> KKTInfeasible:
    """The one feasibility verdict of output feedback (section 9): another solver's "infeasible" stands
    only when the exact sparse solve (solve_sparse: Clarabel's LDL' and max |C z - b| <= 1e3 tol) fails
    too; then its KKTInfeasible (residual and least-squares iterate) is returned. When the sparse solve
    succeeds the claim was a solver's failure on a feasible problem: SolverError."""
    try:
        solve_sparse(qp)
    except KKTInfeasible as exc:
        return exc
    raise SolverError(f"{claim}, but the exact sparse solve finds a closed loop that meets every constraint; "
                      f"use solver 'sparse' (or 'auto')", status="not_converged")


def solve_assembled(qp: QPData, plant: Plant, meas: Measurement, solver: str = "auto", quiet: bool = True):
    """Solve the assembled problem `qp` as synthesize_output_feedback does for `solver` (any of
    OUTFB_SOLVERS but "cvxpy"): returns (z, status, solver name, iterations, note, ADMMReport or None).
    Raises KKTInfeasible only on the one verdict (the exact sparse solve fails, or the ADMM finds a
    local problem whose equations are inconsistent, which no global solution survives): the proximal
    KKT's stall heuristic alone never calls a problem infeasible. The infeasibility diagnosis
    (outfb_diagnose) re-solves its relaxations through this function, so its verdicts are compile's."""
    local = qp.n_vars / max(1, plant.n_states + meas.n_sensors)
    admm = None
    if solver == "admm" or (solver == "auto" and qp.n_vars >= ADMM_MIN_VARS and local <= ADMM_MAX_LOCAL):
        admm = _run_admm(qp, strict=solver == "admm", quiet=quiet)
    if admm is not None:
        z, convergence = admm
        return z, "optimal", "admm", convergence.iterations, convergence.summary(), convergence
    if solver == "kkt":
        try:
            z, _, rep = solve_kkt(qp)
        except KKTInfeasible:
            raise confirm_infeasible(qp, "the proximal KKT method stalled") from None
        # no wall times in the notes: they go into the report JSON, the same for the same problem
        how = (f"sparse KKT ({rep.backend} LDL', AMD ordering, factor {rep.factor_nnz} nonzeros), "
               f"{rep.iterations} proximal-multiplier iteration(s)")
        name = f"kkt-{rep.backend}"
    else:
        z, _, rep = solve_sparse(qp)
        how = f"sparse KKT ({rep.backend} supernodal LDL' + iterative refinement)"
        name = rep.backend
    note = (f"{how}: {qp.n_vars} unknowns, {qp.C.shape[0]} equations; constraint residual "
            f"{rep.constraint_residual:.2g}, stationarity residual {rep.stationarity_residual:.2g}")
    return z, "optimal", name, rep.iterations, note, None


def feasible(plant: Plant, problem: SynthesisProblem, meas: Measurement) -> bool:
    """Does section 9's problem have a solution, by compile's own path (solve_assembled with solver
    "auto")? The one verdict the infeasibility diagnosis gives each relaxation it tries."""
    from mesocircuit.synthesis.weights import weight_matrices

    Q, Ru = weight_matrices(plant, problem)
    qp = assemble(plant, problem, meas, supports(plant, problem, meas), Q, Ru)
    try:
        solve_assembled(qp, plant, meas, "auto")
    except KKTInfeasible:
        return False
    return True
