"""One output-feedback design with the given sensors (conventions section 9): the size guard, the supports,
the assembled problem solved by the chosen solver (or the dense cvxpy formulation), the infeasibility
diagnosis when there is no solution, the costs and residuals, and the centralized reference cost."""

from __future__ import annotations

import time

from mesocircuit.core.errors import InfeasibleError
from mesocircuit.synthesis.outfb.dense import solve_cvxpy
from mesocircuit.synthesis.outfb.diagnose import diagnose_output_feedback
from mesocircuit.synthesis.outfb.dispatch import confirm_infeasible, solve_assembled
from mesocircuit.synthesis.outfb.kkt import KKTInfeasible
from mesocircuit.synthesis.outfb.maps import OutputFeedbackMaps, h2_cost, residuals
from mesocircuit.synthesis.outfb.measurement import Measurement
from mesocircuit.synthesis.outfb.qp import assemble, maps_from_vector, supports
from mesocircuit.synthesis.outfb.size import check_output_feedback_size
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem
from mesocircuit.synthesis.weights import weight_matrices

__all__ = ["design_output_feedback"]


def design_output_feedback(plant: Plant, problem: SynthesisProblem, meas: Measurement, solver: str = "auto",
                           reference: bool | None = None, quiet: bool = True) -> OutputFeedbackMaps:
    """Solve section 9's problem with the sensors of `meas` as they are (no sensor selection), after
    synthesize_output_feedback's checks of its arguments (`solver`, `reference` and `quiet` as there):
    refused by the size estimate before anything is built; an infeasible problem raises InfeasibleError
    with a checked diagnosis."""
    if problem.locality is None:
        plant.require_connected("output-feedback synthesis without a locality bound")
    check_output_feedback_size(plant, problem, meas, solver)   # refused by estimate, before anything is built
    Q, Ru = weight_matrices(plant, problem)
    start = time.perf_counter()
    sup = supports(plant, problem, meas)
    qp = None
    notes = []
    iterations = 0
    convergence = None
    try:
        if solver == "cvxpy":
            maps, status = solve_cvxpy(plant, problem, meas, sup, Q, Ru)
            name = "cvxpy-clarabel"
        else:
            qp = assemble(plant, problem, meas, sup, Q, Ru)
            z, status, name, iterations, note, convergence = solve_assembled(qp, plant, meas, solver, quiet=quiet)
            maps = maps_from_vector(qp, z, sup)
            notes.append(note)
    except KKTInfeasible as exc:
        if solver == "cvxpy":  # Clarabel's dense status is confirmed (and the failing equations located)
            qp = assemble(plant, problem, meas, sup, Q, Ru)  # by the one verdict every path shares
            exc = confirm_infeasible(qp, "cvxpy's Clarabel reported the output-feedback problem infeasible")
        raise diagnose_output_feedback(plant, problem, meas, exc.residual, qp=qp, z=exc.z) from None
    elapsed = time.perf_counter() - start
    feas, tails = residuals(plant, meas, maps, problem.fir)
    cost = h2_cost(maps, Q, Ru, meas)
    ref, ref_note = None, "not computed"
    if reference is not False:
        from mesocircuit.synthesis.outfb.reference import (AUTO_DENSE_LIMIT, centralized_h2, fourier_centralized_h2,
                                                           information_text)

        s = problem.sense_delay  # the reference reads what the controller reads: y(0..t-s)
        try:
            fourier = fourier_centralized_h2(plant, meas, Q, Ru, sense_delay=s)
            if fourier is not None:
                ref, ref_note = fourier
            elif reference or plant.n_states <= AUTO_DENSE_LIMIT:
                ref = centralized_h2(plant, meas, Q, Ru, sense_delay=s)
                ref_note = f"centralized optimal (Kalman current estimator + LQR), {information_text(s)}"
            else:
                ref_note = (f"not computed: {plant.n_states} states exceed the default dense-Riccati limit "
                            f"{AUTO_DENSE_LIMIT} and no Fourier decomposition applies (plant or sensors not "
                            f"translation invariant); pass reference=True to force the dense O(n^3) solves")
        except InfeasibleError as exc:
            ref, ref_note = None, f"no centralized reference: {str(exc).splitlines()[0]}"
    return OutputFeedbackMaps(
        plant=plant, problem=problem, measurement=meas, R=maps["R"], N=maps["N"], M=maps["M"], L=maps["L"],
        supports=sup, h2_cost=cost, reference_cost=ref, feasibility_residual=feas, residual=tails,
        solver=name, status=status, solve_time=elapsed, iterations=iterations, notes=tuple(notes),
        reference_note=ref_note, convergence=convergence)
