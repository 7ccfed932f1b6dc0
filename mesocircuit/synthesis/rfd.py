"""Regularization for design (RFD): choose where to actuate. The penalized stage adds
lambda * sum_p ||row p of M||_2 (row p of M(k) stacked over every k: a group lasso, one group per
actuator) to the H2 cost; the actuators whose row survives are kept, and the design is re-solved on the
plant with those actuators only (the SLS toolboxes' two-stage practice). Both costs are recorded.

Solvers of the penalized stage (solver "auto" picks the faster: the reweighted solves without locality, where
each iteration is one shared sparse factorization; on a localized problem they start, and the exact solve takes
over as soon as an actuator starts leaving (then they are slow: actuators leave one at a time) or after a budget
of iterations, a share of the exact solve's modelled cost (synthesis/rfd_auto.py: the rule and its measurements);
benchmarks/rfd_scale.py measures both side by side):
- "irls" (solver auto / columnwise): majorization-minimization of the group norm. At the current row
  norms c_p, lambda ||x_p|| <= lambda (||x_p||^2 / (2 c_p) + c_p / 2), so each iteration is the existing
  separable H2 problem with the input weight R_u + diag(lambda / (2 c_p)) (column-wise or batched KKT
  solves); its solution gives the next c_p, and the penalized objective never increases. A row whose
  norm falls below DROP_TOL times the largest while still shrinking is dropped for the next
  iterations (its actuator leaves the plant; a zero group of the optimum decays geometrically, by the
  ratio of its gradient norm to lambda). Stopping rule: the objective's relative decrease over one
  iteration at most STOP_DECREASE and the largest change of a row norm at most STOP_NORMS times the
  largest norm, or MAX_ITERATIONS (then `converged` is false and a note says so). The iterations reuse their
  setup (synthesis/reweighted.py: hop tables, column context, batched layout built once per active set).
- "cvxpy-clarabel" (solver cvxpy): the exact group lasso as one second-order cone program.

Which actuators survive:
- variant "all-k" (the default): ||row p of M, every k||_2 > KEEP_TOL * max_q ||row q||_2 (relative to
  the design's own scale; exact zeros of the group lasso come out below 1e-9 of it from either solver).
- variant "m1" (SLSpy's SLS_Obj_RFD, as its code does it): the same penalty (SLSpy stacks Phi_u[t][i, :]
  over t = 1..T, i.e. every k of a strictly causal design, although the toolbox papers speak of M(1)), but
  `getActs_RFD` keeps actuator i when ||Phi_u[1][i, :]||_2 = ||row i of M(1)||_2 > 1e-4, an absolute
  threshold on M(1) only. It can drop an actuator that the optimum still uses at later k (on SLSpy's
  random chain at lambda = 100 it drops actuators whose full row has norm 2.6e-3).

With a coupled objective (H-inf, L1, eps1, one-to-one, H2 + mu L1: objectives.py) or approx_locality / robust
(approx_local.py) the penalty is added to that problem's own objective and constraints in the exact cvxpy solve
(the reweighted solves are H2 problems), and the final design is re-solved with the same objective; the record's
`penalized_value` / `final_value` are that objective's values (`objective` = penalized_value + lambda * penalty,
SLSpy's optimal value when it runs SLS_Obj_RFD beside SLS_Obj_HInf, SLS_Obj_L1 or SLS_Cons_ApproxdLocalized).

The final design's normalized cost divides its H2 by the LQR cost of the full plant (every candidate
actuator), so the curve over lambda compares against one reference. rfd chooses actuators of state feedback
(SLS, M-Design); choosing sensors under output feedback is rfd_sensors (synthesis/outfb/sensors.py)."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InfeasibleError, InputError
from mesocircuit.synthesis.objectives import objective_name
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import RunSettings, SynthesisProblem
from mesocircuit.synthesis.reweighted import ReweightedH2, actuator_subplant
from mesocircuit.synthesis.rfd_auto import AUTO_LEAVING, auto_iteration_budget
from mesocircuit.synthesis.weights import weight_matrices

__all__ = ["RfdRecord", "synthesize_rfd", "row_norms", "actuator_subplant", "KEEP_TOL", "SLSPY_M1_TOL"]

KEEP_TOL = 1e-4          # all-k: kept when the row norm exceeds this fraction of the largest
SLSPY_M1_TOL = 1e-4      # m1: kept when ||row p of M(1)||_2 exceeds this (absolute; SLSpy's getActs_RFD)
DROP_TOL = 1e-6          # IRLS: a shrinking row below this fraction of the largest leaves the iteration
STOP_DECREASE = 1e-11    # IRLS stopping rule: relative decrease of the penalized objective per iteration
STOP_NORMS = 1e-7        # ... and largest row-norm change relative to the largest row norm
MAX_ITERATIONS = 2000
SHRINK_RATIO, SHRINK_STEPS, SHRINK_TOL = 0.999, 3, 1e-4  # ... or a row below 1e-4 of the largest that
                                                         # shrank three iterations running
PROBE_TOL = 1e-6         # the dropped rows are probed at this fraction of the largest row norm
ANDERSON_WINDOW = 12     # iterations the Anderson mixing remembers (6 before: 50 -> 42 iterations on a jittered
                         # 100-node ring at d = 2, lambda = 30; 34 -> 24 at 20 nodes; 64 -> 50 at 1000)
_MAX_EXTRA_WEIGHT = 1e10  # a majorizer weight beyond this forces the row to zero (weights above 1e12 are refused)


@dataclass(frozen=True, eq=False)
class RfdRecord:
    """What the RFD stage found: `row_norms[p]` = ||row p of M over every k|| and `m1_norms[p]` =
    ||row p of M(1)|| at the penalized optimum (original actuator indices), `kept` the surviving actuators
    (by `variant`'s rule, `threshold` the absolute value it used), the penalized stage's H2 and penalty,
    and the final (re-solved) design's H2 and normalized cost."""

    lam: float
    variant: str
    solver: str
    iterations: int
    converged: bool
    row_norms: np.ndarray
    m1_norms: np.ndarray
    kept: np.ndarray
    kept_nodes: np.ndarray
    candidate_nodes: np.ndarray
    threshold: float
    rule: str
    unpenalized_h2: float
    penalized_h2: float
    penalty: float
    final_h2: float
    final_normalized: float | None
    seconds: float
    objective_name: str = "h2"              # what the design minimizes besides the penalty (e.g. "hinf", "h2+robust")
    penalized_value: float | None = None    # its value at the penalized optimum (None: H2, = penalized_h2)
    final_value: float | None = None        # and the re-solved design's

    @property
    def objective(self) -> float:
        own = self.penalized_h2 if self.penalized_value is None else self.penalized_value
        return own + self.lam * self.penalty

    def to_dict(self) -> dict:
        from mesocircuit.core.display import json_number as num

        return {"lambda": float(self.lam), "variant": self.variant, "solver": self.solver,
                "iterations": int(self.iterations), "converged": bool(self.converged),
                "candidates": int(self.row_norms.size), "kept": [int(p) for p in self.kept],
                "kept_nodes": [int(v) for v in self.kept_nodes], "rule": self.rule,
                "threshold": num(self.threshold), "row_norms": [num(float(c)) for c in self.row_norms],
                "unpenalized_h2": num(self.unpenalized_h2), "penalized_h2": num(self.penalized_h2),
                "penalty": num(self.penalty), "objective": num(self.objective), "final_h2": num(self.final_h2),
                "final_normalized": num(self.final_normalized), "objective_name": self.objective_name,
                "penalized_value": num(self.penalized_h2 if self.penalized_value is None else self.penalized_value),
                "final_value": num(self.final_h2 if self.final_value is None else self.final_value)}


def row_norms(M) -> np.ndarray:
    """||row p of M(k) stacked over every k||_2 for each actuator p (M: the per-k CSR elements)."""
    stacked = sp.hstack(list(M), format="csr")
    return np.sqrt(np.asarray(stacked.multiply(stacked).sum(axis=1)).ravel())


def synthesize_rfd(plant: Plant, problem: SynthesisProblem, settings: RunSettings | None, synthesize):
    """The penalized stage, the kept actuators and the final design re-solved with them: the final
    ClosedLoopMaps (on the plant with the kept actuators only) carrying the RfdRecord as `.rfd`.
    `synthesize`: the solver of the unpenalized designs (solve.synthesize, handed in by solve.py so that
    this module imports no path back to it)."""
    settings = RunSettings() if settings is None else settings
    start = time.perf_counter()
    lam = float(problem.rfd)
    plain = problem.replace(rfd=None)
    _, Ru = weight_matrices(plant, plain)
    exact, switched = settings.solver == "cvxpy" or _needs_exact(plain, settings), None
    full = synthesize(plant, plain, settings)           # lambda = 0: the starting point and the LQR reference
    quiet = settings.replace(lqr_reference=False, quiet=True)   # the inner solves: no bars, no reference
    value = None     # the objective's own value at the penalized optimum (None: H2, = h2)
    if not exact:
        # auto on a localized problem: the exact group lasso takes over when the reweighted solves see an actuator
        # leave or run past their budget (synthesis/rfd_auto.py)
        budget = auto_iteration_budget(plant, plain) if settings.solver == "auto" else None
        probe = budget is not None
        norms, m1, h2, iterations, converged, leaving = _penalized_irls(
            plant, plain, Ru, lam, full, settings, MAX_ITERATIONS if budget is None else min(budget, MAX_ITERATIONS),
            probe)
        solver = "irls"
        if probe and not converged:
            exact, switched = True, (iterations, leaving)
    if exact:
        norms, m1, h2, value = _penalized_cvxpy(plant, plain, lam)
        iterations, converged, solver = 1, True, "cvxpy-clarabel"
        value = None if objective_name(plain) == "h2" and plain.approx_locality is None else value
    if problem.rfd_variant == "m1":
        threshold, rule = SLSPY_M1_TOL, "||row p of M(1)||_2 > 1e-4 (absolute; SLSpy's getActs_RFD)"
        kept = np.flatnonzero(m1 > threshold)
    else:
        threshold = KEEP_TOL * float(norms.max(initial=0.0))
        rule = "||row p of M over every k||_2 > 1e-4 * the largest row norm"
        kept = np.flatnonzero(norms > threshold) if threshold > 0 else np.arange(0)
    if kept.size == 0:
        raise InputError(f"rfd = {lam:g} drops every actuator (no row of M survives {rule}); use a smaller rfd")
    sub = actuator_subplant(plant, kept)
    final_problem = plain if np.isscalar(plain.input_weight) else plain.replace(
        input_weight=sp.csr_array(Ru[kept][:, kept]).toarray())
    final = synthesize(sub, final_problem, quiet)
    normalized = None if full.lqr_cost is None or full.lqr_cost <= 0 else final.h2_cost / full.lqr_cost
    record = RfdRecord(lam=lam, variant=problem.rfd_variant, solver=solver, iterations=iterations,
                       converged=converged, row_norms=norms, m1_norms=m1, kept=kept,
                       kept_nodes=np.unique(plant.actuator_node[kept]), candidate_nodes=np.unique(plant.actuator_node),
                       threshold=threshold, rule=rule, unpenalized_h2=full.h2_cost, penalized_h2=h2,
                       objective_name=_objective_label(plain), penalized_value=value,
                       final_value=None if value is None else _design_value(final),
                       penalty=float(norms.sum()), final_h2=final.h2_cost, final_normalized=normalized,
                       seconds=time.perf_counter() - start)
    nodes = ", ".join(str(int(v)) for v in record.kept_nodes)
    normal = "" if normalized is None else f" (normalized {normalized:.4f})"
    notes = [f"rfd: lambda = {lam:g} ({problem.rfd_variant}) keeps {kept.size} of {plant.n_inputs} actuators, at nodes "
             f"[{nodes}] ({solver}, {iterations} iteration(s)); penalized-stage H2 {h2:.6g}, this design re-solved "
             f"with those only: H2 {final.h2_cost:.6g}{normal}"]
    if value is not None:
        notes.append(f"rfd: objective {record.objective_name}: {value:.6g} at the penalized optimum (penalty "
                     f"{record.penalty:.6g}), {record.final_value:.6g} re-solved with the kept actuators")
    if switched is not None:
        why = ("an actuator started leaving (actuators leave one at a time, slowly)" if switched[1] else
               "they had not converged")
        notes.append(f"rfd: solver auto: after {switched[0]} reweighted iterations {why}, so the exact group lasso "
                     f"(one cvxpy/Clarabel solve, expected faster from here on a localized problem) solved it")
    if not converged:
        notes.append(f"rfd: the reweighted solves stopped after {iterations} iterations before the stopping rule "
                     f"held; the kept actuators may differ from the exact group lasso (try solver = \"cvxpy\")")
    return dataclasses.replace(final, problem=final_problem.replace(rfd=lam, rfd_variant=problem.rfd_variant),
                               lqr_cost=full.lqr_cost, lqr_method=full.lqr_method,
                               lqr_note=f"{full.lqr_note}; of the plant with every candidate actuator",
                               notes=tuple(n for n in final.notes if n != final.lqr_note) + tuple(notes), rfd=record,
                               solve_time=time.perf_counter() - start)


def _needs_exact(problem: SynthesisProblem, settings: RunSettings) -> bool:
    """A coupled objective (H-inf, L1, ...) or approx_locality / robust: the reweighted solves are H2 problems,
    so the exact group lasso (cvxpy) solves the penalized stage; solver "columnwise" is refused for them."""
    from mesocircuit.synthesis.objectives import couples_columns

    if not (couples_columns(problem) or problem.approx_locality is not None):
        return False
    if settings.solver == "columnwise":
        raise InputError(f"rfd with {_objective_label(problem)!r} is solved as one cvxpy/Clarabel problem (the "
                         f"reweighted column-wise solves minimize H2 only); use solver \"auto\" or \"cvxpy\"")
    return True


def _objective_label(problem: SynthesisProblem) -> str:
    from mesocircuit.synthesis.objectives import objective_name

    name = objective_name(problem)
    return name if problem.approx_locality is None else f"{name}+robust"


def _design_value(maps) -> float:
    """The objective a design minimized, on its maps: H2 + rob_coeff * ||Delta||_inf with approx_locality, else
    objectives.objective_value."""
    from mesocircuit.synthesis.objectives import objective_value

    if maps.approx is not None:
        return float(maps.approx.objective)
    Q, Ru = weight_matrices(maps.plant, maps.problem)
    return float(objective_value(maps.problem, maps.R, maps.M, Q, Ru, maps.h2_cost))


def _penalized_irls(plant, problem, Ru, lam, full, settings, budget: int = MAX_ITERATIONS, stop_leaving=False):
    """Majorization-minimization (module docstring), accelerated by Anderson mixing of the row norms (an
    extrapolated point is kept only when it lowers the penalized objective, else the plain step is taken):
    (row norms, M(1) row norms, H2, iterations, converged, stopped because an actuator started leaving: with
    `stop_leaving`, when a row that shrank SHRINK_STEPS iterations running is below AUTO_LEAVING of the largest)."""
    from mesocircuit.synthesis.maps import h2_cost
    from mesocircuit.synthesis.hops import hops_within, locality_hops

    m = plant.n_inputs
    Q, _ = weight_matrices(plant, problem)
    rmax = problem.radius(np.arange(problem.T + 1)).max()
    wide = locality_hops(plant, problem.directed, rmax + 1 if np.isfinite(rmax) else None)
    solver = ReweightedH2(plant, problem, Q, wide, hops_within(wide, rmax), settings.share_identical)  # built once
    diag = Ru.diagonal()
    diagonal = sp.csr_array(Ru - sp.diags(diag)).count_nonzero() == 0
    active = np.ones(m, dtype=bool)
    frozen = np.zeros(m, dtype=bool)          # rows whose removal made the problem infeasible
    dropped = np.zeros(m, dtype=bool)         # dropped by the last accepted iteration
    c = row_norms(full.M)                     # the point solved next (row norms behind the weights)
    accepted, saved = c.copy(), c.copy()      # the plain next point, and the norms before the last drop
    objective, h2 = full.h2_cost + lam * float(c.sum()), full.h2_cost
    m1 = _m1_norms(full.M, np.arange(m), m)
    history: list[tuple[np.ndarray, np.ndarray]] = []
    shrinking = np.zeros(m, dtype=np.int64)   # consecutive iterations a row shrank by SHRINK_RATIO or more
    ever_dropped = np.zeros(m, dtype=bool)
    iterations, converged, extrapolated = 0, lam == 0.0, False
    while not converged and iterations < budget:
        act = np.flatnonzero(active)
        if act.size == 0:
            raise InputError(f"rfd = {lam:g} drops every actuator (the reweighted solves drive every row of M to "
                             f"zero); use a smaller rfd")
        iterations += 1
        try:
            R, M = _weighted_solve(solver, Ru, diag, diagonal, act, lam / (2.0 * c[act]))
        except InfeasibleError:
            if not dropped.any():
                raise
            # the rows just dropped are needed for feasibility: restore them and never drop them again
            active |= dropped
            frozen |= dropped
            c = accepted.copy()
            c[dropped] = saved[dropped]
            dropped[:] = False
            history.clear()
            continue
        new = np.zeros(m)
        new[act] = row_norms(M)
        cost = h2_cost(R, M, Q, sp.csr_array(Ru[act][:, act]))
        new_objective = cost + lam * float(new.sum())
        if extrapolated and new_objective > objective:
            c, extrapolated = accepted.copy(), False   # the extrapolation did not pay: take the plain step
            history.clear()
            continue
        largest = float(new.max(initial=0.0))
        converged = (objective - new_objective <= STOP_DECREASE * abs(new_objective)
                     and float(np.abs(new - c).max(initial=0.0)) <= STOP_NORMS * largest)
        objective, h2, m1 = new_objective, cost, _m1_norms(M, act, m)
        shrinking = np.where(active & (new <= SHRINK_RATIO * accepted), shrinking + 1, 0)
        leaving = active & ~frozen & (shrinking >= SHRINK_STEPS) & (new < AUTO_LEAVING * largest)
        if stop_leaving and not converged and leaving.any():
            return new, m1, h2, iterations, False, True
        too_heavy = lam / (2.0 * np.maximum(new, 1e-300)) > _MAX_EXTRA_WEIGHT
        dropped = active & ~frozen & (((new < DROP_TOL * largest) & (new < accepted)) | too_heavy
                                      | ((new < SHRINK_TOL * largest) & (shrinking >= SHRINK_STEPS)))
        if dropped.any():
            converged = False
            saved = new.copy()
            ever_dropped |= dropped
            active &= ~dropped
            new[dropped] = 0.0
            m1[dropped] = 0.0
            history.clear()
        else:
            history.append((c[active], new[active]))
            del history[:-ANDERSON_WINDOW]
        accepted = new
        c, extrapolated = _anderson(history, new, active)
        if converged and ever_dropped.any():
            # optimality of the dropped rows: probed at a tiny norm, a zero row of the optimum shrinks (its
            # ratio is its gradient norm over lambda, at most 1); one that grows comes back, for good
            probe = accepted.copy()
            probe[ever_dropped] = PROBE_TOL * largest
            act = np.flatnonzero(active | ever_dropped)
            iterations += 1
            grown = np.zeros(m)
            grown[act] = row_norms(_weighted_solve(solver, Ru, diag, diagonal, act, lam / (2.0 * probe[act]))[1])
            back = ever_dropped & (grown > probe * (1.0 + 1e-3))
            ever_dropped[:] = False
            if back.any():
                active |= back
                frozen |= back
                c = probe
                c[back] = grown[back]
                converged = False
                history.clear()
    return accepted, m1, h2, iterations, converged, False


def _weighted_solve(solver, Ru, diag, diagonal, act, extra):
    """(R, M) of the H2 design with the actuators `act` only and the input weight R_u + diag(extra)
    (`solver`: the reweighted.ReweightedH2 whose setup every iteration reuses)."""
    extra = np.minimum(extra, _MAX_EXTRA_WEIGHT)
    weight = diag[act] + extra if diagonal else Ru[act][:, act].toarray() + np.diag(extra)
    return solver.solve(act, weight)


def _anderson(history, plain: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, bool]:
    """The next point: Anderson mixing of the fixed-point map c -> row norms over `history` (pairs of
    point, image), or the plain image when there is too little history; a mixed norm below half its plain
    image (the mix heads for zero: a row leaving the design) is held at that half (a small row the optimum
    keeps would climb back only slowly: near zero the plain step scales it by its gradient norm over lambda)."""
    if len(history) < 2:
        return plain, False
    points = np.array([p for p, _ in history])
    images = np.array([g for _, g in history])
    residual = images - points
    d_res, d_img = np.diff(residual, axis=0), np.diff(images, axis=0)
    gamma = np.linalg.lstsq(d_res.T, residual[-1], rcond=None)[0]
    mixed = images[-1] - d_img.T @ gamma
    if not np.all(np.isfinite(mixed)):
        return plain, False
    mixed = np.maximum(mixed, 0.5 * images[-1])
    out = plain.copy()
    out[active] = mixed
    return out, True


def _m1_norms(M, act: np.ndarray, m: int) -> np.ndarray:
    """||row p of M(1)||_2 for the actuators `act` (rows of M, in order), zero for the others."""
    out = np.zeros(m)
    out[act] = np.sqrt(np.asarray(M[1].multiply(M[1]).sum(axis=1)).ravel())
    return out


def _penalized_cvxpy(plant: Plant, problem: SynthesisProblem, lam: float):
    """The exact group lasso in one Clarabel solve over every column's local problem (the variables of
    synthesis/columns.py), added to the problem's own objective (H2, or the coupled H-inf / L1 / ... of
    objectives.py) and, with approx_locality (robust SLS), to the relaxed recursion of approx_local.py:
    (row norms, M(1) row norms, H2, the objective's own value at the penalized optimum)."""
    import warnings

    import cvxpy as cp

    from mesocircuit.core.errors import SolverError
    from mesocircuit.synthesis.columns import ColumnContext, assemble_column
    from mesocircuit.synthesis.objectives import cvxpy_objective, monolithic_tolerance
    from mesocircuit.synthesis.hops import hops_within, locality_hops

    Q, Ru = weight_matrices(plant, problem)
    rmax = problem.radius(np.arange(problem.T + 1)).max()
    wide = locality_hops(plant, problem.directed, rmax + 1 if np.isfinite(rmax) else None)
    ctx = ColumnContext.build(plant, problem, hops_within(wide, rmax), Q, Ru)
    columns = np.arange(plant.n_states)
    if problem.approx_locality is not None:
        from mesocircuit.synthesis.approx_local import relaxed_problem

        relaxed = relaxed_problem(ctx, columns, plant, problem)
        z, cols, H, own, constraints = relaxed.z, relaxed.locals_, relaxed.H, relaxed.objective, relaxed.constraints
        tol = 1e-10
    else:
        cols = [assemble_column(ctx, j) for j in columns]
        H = sp.block_diag([sp.csr_array(c.H) for c in cols], format="csc")
        C = sp.block_diag([sp.csr_array(c.C) for c in cols], format="csc")
        b = np.concatenate([c.b for c in cols])
        z = cp.Variable(H.shape[0])
        own = cvxpy_objective(problem, z, H, cols, plant.n_states, Q, Ru, ctx.m0_free)
        constraints, tol = [C @ z == b], monolithic_tolerance(problem)
    kind = np.concatenate([c.var_kind for c in cols])
    row = np.concatenate([c.var_row for c in cols])
    k = np.concatenate([c.var_k for c in cols])
    groups = [np.flatnonzero((kind == 1) & (row == p)) for p in range(plant.n_inputs)]
    penalty = sum(cp.norm(z[g], 2) for g in groups if g.size)
    prob = cp.Problem(cp.Minimize(own + lam * penalty), constraints)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, max_iter=500)
        except cp.error.SolverError as exc:
            raise SolverError(f"Clarabel failed on the rfd group lasso: {exc}", status="solver_error") from None
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or z.value is None:
        if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            raise InfeasibleError("no closed loop meets the constraints (rfd penalized stage, cvxpy)")
        raise SolverError(f"the rfd group lasso was not solved (cvxpy status {prob.status})", status=str(prob.status))
    zv = np.asarray(z.value)
    norms = np.array([float(np.linalg.norm(zv[g])) for g in groups])
    first = (kind == 1) & (k == 1)
    m1 = np.sqrt(np.bincount(row[first], weights=zv[first] ** 2, minlength=plant.n_inputs))
    h2 = float(0.5 * zv @ (H @ zv))
    return norms, m1, h2, float(own.value)
