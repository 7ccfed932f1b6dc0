"""`synthesize(plant, problem, settings)`: LQR from the DARE, H2 SLS / M-Design column-wise (direct KKT solves,
serial, joblib or Dask) or monolithic (cvxpy + Clarabel), returning frozen ClosedLoopMaps."""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InfeasibleError, InputError, SolverError
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.classes import column_classes, expand_representatives
from mesocircuit.synthesis.batched import batched_context, plan_batches
from mesocircuit.synthesis.extensions import (EXTENSION_TOLERANCE, Extensions, apply_extensions, check_extension_size,
                                              check_extensions)
from mesocircuit.synthesis.columns import (ColumnContext, ColumnInfeasible, ColumnNumericalFailure, assemble_column,
                                           feasibility_tolerance, solve_column_kkt)
from mesocircuit.synthesis.columnwise import column_chunks, column_progress, concat_triplets, solve_chunks
from mesocircuit.synthesis.failures import numerical_failure
from mesocircuit.synthesis.lqr_design import synthesize_lqr
from mesocircuit.synthesis.lqr_fourier import lqr_reference
from mesocircuit.synthesis.maps import ClosedLoopMaps, feasibility_residuals, h2_cost, maps_from_triplets
from mesocircuit.synthesis.objectives import (check_monolithic, couples_columns, cvxpy_objective,
                                              monolithic_tolerance, objective_note, objective_value)
from mesocircuit.synthesis.hops import hops_within, locality_hops, state_pairs, transposed
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import RunSettings, SynthesisProblem, worker_count
from mesocircuit.synthesis.weights import weight_matrices
from mesocircuit.synthesis.workload import AUTO_PARALLEL_BATCHED_WORK, AUTO_PARALLEL_COLUMNS

__all__ = ["synthesize"]


def synthesize(plant: Plant, problem: SynthesisProblem, settings: RunSettings | None = None, *,
               extra_constraints=None, extra_objective=None) -> ClosedLoopMaps:
    """Solve a synthesis problem on a plant: the closed-loop maps R(k), M(k), k = 0..T.

    SLS and M-Design minimize the objective over the maps that satisfy the recursion
    R(k+1) = A R(k) + B M(k) and the locality and delay supports; LQR solves the DARE for the
    static gain K and stores its impulse response truncated at T. The column-wise solver solves
    each column (one disturbance) on its own, in parallel where `settings` allow.

    Parameters
    ----------
    plant : Plant
        The plant to control.
    problem : SynthesisProblem
        What to synthesize.
    settings : RunSettings, optional
        How to solve it (default: ``RunSettings()``, serial or automatic workers, quiet).
    extra_constraints : callable, optional
        ``extra_constraints(R, M)`` returns a list of cvxpy constraints on the lists of cvxpy
        expressions R[k], M[k], k = 0..T; the problem is then solved as one cvxpy problem.
    extra_objective : callable, optional
        ``extra_objective(R, M)`` returns a scalar convex cvxpy expression added to the objective.

    Returns
    -------
    ClosedLoopMaps
        The spectral elements, their supports, the H2 cost and the LQR reference.

    Raises
    ------
    TypeError
        `plant`, `problem` or `settings` of the wrong type, or an extension that is not callable.
    InputError
        A problem that does not fit the plant (weights of the wrong shape, a disconnected plant
        without a locality bound) or too large for this machine (`SizeError`).
    InfeasibleError
        No maps satisfy the constraints (e.g. an FIR horizon the plant cannot reach); the message
        names the cause and the relaxations checked to work.
    SolverError
        The solver returned no usable solution (`NumericalError` for a numerical failure).

    Examples
    --------
    >>> import mesocircuit as mc
    >>> problem = mc.SynthesisProblem(method="sls", horizon=20, locality=2, comm_speed=1)
    >>> maps = mc.synthesize(mc.ring(), problem)
    >>> len(maps.R), maps.R[1].shape, maps.M[1].shape
    (21, (8, 8), (4, 8))
    >>> round(maps.normalized_cost, 3)      # J / J_LQR, the paper's 1.037
    1.037
    """
    settings, ext = _checked_arguments(plant, problem, settings, extra_constraints, extra_objective)
    if problem.rfd is not None and problem.method != Method.LQR:
        from mesocircuit.synthesis.rfd import synthesize_rfd  # penalized stage, kept actuators, re-solve

        return synthesize_rfd(plant, problem, settings, synthesize)
    Q, Ru = weight_matrices(plant, problem)
    if problem.method == Method.LQR:
        return synthesize_lqr(plant, problem, Q, Ru)
    if problem.locality is None:
        plant.require_connected("synthesis without a locality bound (every node may reach every other)")
    start = time.perf_counter()
    radius = problem.radius(np.arange(problem.T + 1))
    rmax = radius.max()
    # one breadth-first search serves the supports (radius rmax) and the column classes (rmax + 1); row u
    # holds the nodes a disturbance at u may reach (locality_graph "directed": along A's couplings)
    wide_hops = locality_hops(plant, problem.directed, rmax + 1 if np.isfinite(rmax) else None)
    node_hops = hops_within(wide_hops, rmax)
    ctx = ColumnContext.build(plant, problem, node_hops, Q, Ru)
    columns = np.arange(plant.n_states)
    coupled = couples_columns(problem)  # H-inf, L1, H2 + mu L1: one cvxpy problem (synthesis/objectives.py)
    triplets, status, solver, backend, notes, gamma = _solve(ctx, columns, plant, problem, settings, ext, wide_hops)
    R, M = maps_from_triplets(triplets, plant, problem.T)
    elapsed = time.perf_counter() - start
    feas, delta, h2 = _checked_costs(plant, problem, R, M, Q, Ru)
    if coupled:
        notes.insert(0, objective_note(problem, objective_value(problem, R, M, Q, Ru, h2)))
    with np.errstate(all="ignore"):
        reference = lqr_reference(plant, Q, Ru, settings.lqr_reference)
    lqr = reference.cost
    pair_table = transposed(node_hops) if problem.directed else node_hops   # [receiver, source]
    state_hops = state_pairs(pair_table, plant.state_node, plant.state_node)
    act_hops = state_pairs(pair_table, plant.actuator_node, plant.state_node)
    if reference.method != "dense":
        notes.append(reference.note)
    if gamma is not None:
        from mesocircuit.synthesis.approx_local import approx_result

        approx = approx_result(plant, problem, R, M, gamma, h2)
        notes.append(approx.summary)
    return ClosedLoopMaps(
        plant=plant, problem=problem, R=tuple(R), M=tuple(M), state_hops=state_hops, actuator_hops=act_hops,
        radius=radius, h2_cost=h2, lqr_cost=lqr, feasibility_residual=feas,
        residual=None if problem.fir else delta, solver=solver, backend=backend, status=status,
        solve_time=elapsed,
        notes=tuple(notes), lqr_method=reference.method, lqr_note=reference.note,
        **({} if gamma is None else {"approx": approx}),
        extensions=tuple(name for name, f in (("constraints", ext.constraints), ("objective", ext.objective)) if f),
    )


def _checked_arguments(plant, problem, settings, extra_constraints, extra_objective):
    """(settings, Extensions) after synthesize's checks of its arguments (TypeError, InputError)."""
    if not isinstance(plant, Plant):
        raise TypeError(f"synthesize needs a Plant, got {type(plant).__name__}")
    if not isinstance(problem, SynthesisProblem):
        raise TypeError(f"synthesize needs a SynthesisProblem, got {type(problem).__name__}")
    settings = RunSettings() if settings is None else settings
    if not isinstance(settings, RunSettings):
        raise TypeError(f"synthesize needs RunSettings (or None), got {type(settings).__name__}")
    ext = check_extensions(extra_constraints, extra_objective, problem)
    if problem.rfd_sensors is not None:
        raise InputError("rfd_sensors chooses sensors under output feedback (feedback = \"output\"); state feedback "
                         "reads every state: drop rfd_sensors, or use rfd to choose actuators")
    return settings, ext


def _checked_costs(plant, problem, R, M, Q, Ru):
    """(feasibility residuals, Delta, H2 cost) of the solved maps; NumericalError when they overflow."""
    with np.errstate(all="ignore"):  # ill-scaled maps overflow here: reported below, never warned about
        feas, delta = feasibility_residuals(plant, R, M, problem.fir)
        h2 = h2_cost(R, M, Q, Ru)
    if not (np.isfinite(h2) and np.all(np.isfinite(feas))):
        raise numerical_failure(f"the H2 cost or the feasibility residual of the solved maps overflows float64",
                                plant, problem)
    return feas, delta, h2


def _solve(ctx, columns, plant, problem, settings, ext, wide_hops):
    """The maps' entries by the path the problem asks for: approximate localization's one cvxpy solve
    (approx_local.py), the monolithic cvxpy solve (a coupled objective, extension hooks, or solver
    "cvxpy"), else column by column. Returns (triplets, status, solver, backend, notes, gamma)."""
    if problem.approx_locality is not None:
        from mesocircuit.synthesis.approx_local import solve_approx_local

        triplets, status, solver, notes, gamma = solve_approx_local(ctx, columns, plant, problem)
        return triplets, status, solver, "serial", list(notes), gamma
    if settings.solver == "cvxpy" or couples_columns(problem) or ext.any:
        triplets, status, solver, notes = _solve_monolithic(ctx, columns, plant, problem, settings, ext)
        return triplets, status, solver, "serial", list(notes), None
    triplets, status, backend, note = _solve_columnwise(ctx, columns, plant, problem, settings, wide_hops)
    return triplets, status, "columnwise", backend, [note], None


# ---------------------------------------------------------------- column-wise (direct KKT)

def _solve_columnwise(ctx, columns, plant, problem, settings, wide_hops):
    from mesocircuit.synthesis.reweighted import shares_one_problem, solve_shared_columns

    if shares_one_problem(ctx):   # no locality: every column has one local problem, one factorization for all
        from mesocircuit.core.threads import one_blas_thread

        try:
            with column_progress(settings, columns.size, "synthesis") as bar, one_blas_thread():
                triplets = solve_shared_columns(ctx, plant.n_states)
                bar.advance(columns.size)
        except ColumnInfeasible as exc:
            raise _diagnose_infeasible(plant, problem, exc.column, exc.residual) from None
        except ColumnNumericalFailure as exc:
            raise numerical_failure(str(exc), plant, problem, exc.column) from None
        return triplets, "optimal", "serial", (f"column-wise: every one of the {columns.size} columns has the same "
                                               f"local problem (no locality): one sparse KKT factorization serves all")
    if settings.share_identical and not problem.directed:   # classes and batches assume symmetric balls
        classes = column_classes(plant, ctx.Q, ctx.Ru, float(ctx.radius_R.max()), wide_hops)
    else:
        classes = column_classes(plant, ctx.Q, ctx.Ru, np.inf, wide_hops)  # one class per column
    reps = classes.representative
    if not problem.directed:
        ctx = batched_context(ctx, plant, wide_hops)
    n_jobs = settings.n_jobs
    if n_jobs is None:  # by the work actually done: columns solved (batched: times ball^3 T)
        if ctx.layout is None:
            n_jobs = -1 if reps.size >= AUTO_PARALLEL_COLUMNS else 1
        else:
            work = reps.size * float(ctx.layout.ball.shape[1]) ** 3 * ctx.T
            n_jobs = -1 if work >= AUTO_PARALLEL_BATCHED_WORK else 1
    workers, clamped = worker_count(n_jobs, reps.size)  # at most the cores and the columns to solve
    chunks = column_chunks(reps, workers) if ctx.layout is None else plan_batches(ctx.layout, reps, ctx.T)
    if len(chunks) < workers:
        workers, clamped = worker_count(n_jobs, len(chunks))
    try:
        with column_progress(settings, reps.size, "synthesis") as bar:
            results, mode = solve_chunks(ctx, chunks, settings, workers, bar)
    except ColumnInfeasible as exc:
        raise _diagnose_infeasible(plant, problem, exc.column, exc.residual) from None
    except ColumnNumericalFailure as exc:
        raise numerical_failure(str(exc), plant, problem, exc.column) from None
    triplets = concat_triplets(results)
    if classes.n_classes < columns.size:
        triplets = expand_representatives(classes, plant, reps, triplets)
    note = (f"column-wise: {classes.n_classes} distinct local problem(s) solved for {columns.size} columns "
            f"(columns with identical neighbourhoods share one solve)" + (f"; {clamped}" if clamped else ""))
    return triplets, "optimal", mode, note


# ---------------------------------------------------------------- monolithic (cvxpy + Clarabel)

def _solve_monolithic(ctx, columns, plant, problem, settings, ext: Extensions = Extensions()):
    """One Clarabel solve of every column at once, polished column by column onto the constraints;
    returns (triplets, status, solver name, notes): cvxpy's status when it is not plainly "optimal"
    and every warning cvxpy raised become notes on the maps (never a raw warning on the terminal)."""
    import warnings

    import cvxpy as cp

    try:
        if couples_columns(problem):  # R(k)[j, j], k = 1..T, are unknowns of every column: refuse early
            check_monolithic(problem, settings, columns.size * problem.T, exact=False)
        locals_ = [assemble_column(ctx, int(j)) for j in columns]
        if couples_columns(problem):
            check_monolithic(problem, settings, sum(c.var_k.size for c in locals_))
        if ext.any:
            check_extension_size(settings, sum(c.var_k.size for c in locals_))
        H = sp.block_diag([sp.csr_array(c.H) for c in locals_], format="csc")
        C = sp.block_diag([sp.csr_array(c.C) for c in locals_], format="csc")
        b = np.concatenate([c.b for c in locals_])
        z = cp.Variable(H.shape[0])
        objective, constraints = apply_extensions(
            ext, z, locals_, plant, problem.T,
            cvxpy_objective(problem, z, H, locals_, plant.n_states, ctx.Q, ctx.Ru, ctx.m0_free), [C @ z == b])
        prob = cp.Problem(cp.Minimize(objective), constraints)
        with warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
            warnings.simplefilter("always")
            tol = monolithic_tolerance(problem) if not ext.any else EXTENSION_TOLERANCE
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, max_iter=500)
    except cp.error.SolverError as exc:
        raise SolverError(f"Clarabel failed on the monolithic problem: {exc}", status="solver_error") from None
    status = str(prob.status)
    notes = []
    if status != cp.OPTIMAL:
        notes.append(f"cvxpy/Clarabel status: {status} (the solver stopped short of its {tol:g} accuracy"
                     + ("" if couples_columns(problem) else "; the column-wise solver, the default, is exact") + ")")
    for message in dict.fromkeys(str(w.message).strip().split("\n")[0] for w in caught):  # once each, in order
        notes.append(f"cvxpy: {message}")
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        worst = _worst_column(locals_, plant, problem)
        raise _diagnose_infeasible(plant, problem, worst, float("nan"))
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or z.value is None:
        raise SolverError("the monolithic SLS problem was not solved", status=status)
    # polish: project each column onto its affine constraints (least-norm correction); a column still
    # violating them beyond round-off (the rule the column-wise solver uses) is infeasible. One BLAS thread:
    # these small least-squares solves run 3x slower with threads on a busy machine, and bits stay the same
    from mesocircuit.core.threads import one_blas_thread

    values, offset = [], 0
    with np.errstate(all="ignore"), one_blas_thread():
        for col in locals_:
            zc = np.array(z.value[offset:offset + col.H.shape[0]])
            offset += col.H.shape[0]
            if col.C.size:
                fix = np.linalg.lstsq(col.C, col.C @ zc - col.b, rcond=None)[0]
                zc = zc - fix
                if not np.all(np.isfinite(zc)):
                    raise numerical_failure(f"column {col.column}: the cvxpy solution overflows float64", plant,
                                            problem)
                misses = np.abs(col.C @ zc - col.b).max(initial=0.0) > feasibility_tolerance(col.C, col.b, zc)
                if misses or status != cp.OPTIMAL:
                    # a missed polish or an inaccurate solve is no verdict: the column solver's (the one rule) decides
                    try:
                        exact = solve_column_kkt(col)
                    except ColumnInfeasible:
                        raise _diagnose_infeasible(plant, problem, col.column, float("nan")) from None
                    except ColumnNumericalFailure as exc:
                        raise numerical_failure(str(exc), plant, problem, col.column) from None
                    if not misses:
                        values.append(zc)
                        continue
                    if couples_columns(problem):
                        raise numerical_failure(f"column {col.column}: the cvxpy/Clarabel point misses the "
                                                f"constraints beyond round-off although the column is feasible",
                                                plant, problem, col.column)
                    notes.append(f"column {col.column}: cvxpy/Clarabel's point missed the constraints; the exact "
                                 f"column-wise optimum replaced it")
                    zc = exact
            values.append(zc)
    triplets = (np.concatenate([c.var_kind for c in locals_]), np.concatenate([c.var_k for c in locals_]),
                np.concatenate([c.var_row for c in locals_]),
                np.concatenate([np.full(c.H.shape[0], c.column) for c in locals_]), np.concatenate(values))
    return triplets, status, "cvxpy-clarabel", notes


def _worst_column(locals_, plant, problem) -> int:
    for col in locals_:
        try:
            solve_column_kkt(col)
        except ColumnInfeasible:
            return col.column
        except ColumnNumericalFailure as exc:
            raise numerical_failure(str(exc), plant, problem, exc.column) from None
    return locals_[0].column


# ---------------------------------------------------------------- infeasibility diagnosis

def _diagnose_infeasible(plant: Plant, problem: SynthesisProblem, column: int, residual: float):
    """InfeasibleError carrying the diagnosis (synthesis/diagnosis.py): cause and checked remedies
    (the sensing delay among the relaxations tried)."""
    from mesocircuit.synthesis.approx_local import approx_remedy   # solved and checked stable, small plants only
    from mesocircuit.synthesis.diagnose import diagnose

    try:
        diagnosis = diagnose(plant, problem, column,
                             solved_remedies=lambda p, q: approx_remedy(p, q, synthesize=synthesize))
    except ColumnNumericalFailure as exc:
        return numerical_failure(str(exc), plant, problem, exc.column)
    node = int(plant.state_node[column])
    res = "" if not np.isfinite(residual) else f"; constraint residual {residual:.3g}"
    if diagnosis.cause == "sense_delay":
        return InfeasibleError(f"the sensing delay s = {problem.sense_delay} makes the problem infeasible: no closed "
                               f"loop meets it for a disturbance at state {column} (node {node}), although one "
                               f"exists with a shorter one{res}", diagnosis=diagnosis)
    return InfeasibleError(f"no closed loop meets the constraints for a disturbance at state {column} "
                           f"(node {node}){res}", diagnosis=diagnosis)
