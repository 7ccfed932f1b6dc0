"""Robust SLS and approximate localization, one problem (SLSpy's SLS_Cons_Robust, and SLS_Cons_ApproxdLocalized =
SLS_Cons_dLocalized + SLS_Cons_Robust, "virtual localization": the same relaxation under the problem's locality;
`SynthesisProblem(robust=c)` and `approx_locality=c` set the one coefficient): the SLS recursion is relaxed to R(k+1) = A R(k) + B M(k) + Delta(k), R(1) = I + Delta(0),
-Delta(T) = A R(T) + B M(T) (FIR: Delta(T) = 0), with ||[Delta(0) .. Delta(T)]||_inf <= gamma (the largest
row sum of |Delta| over every k and column: SLSpy's cp.norm(cp.bmat([Delta]), 'inf')) and the cost
H2 + rob_coeff * gamma, so that a locality that is infeasible exactly still gets a controller. This module
owns that problem (one cvxpy/Clarabel solve built from the column-wise assembly of columns.py), its result
(`ApproxLocality`: gamma, the Delta the maps carry, the implemented loop's radius), the remedy the
infeasibility diagnosis proposes, and the response the compiled graph must reproduce.

Why one monolithic solve: the row sums couple every column whose Delta reaches a row (n budgets, not one
scalar), so a column-wise split needs a dual over n multipliers with a weighted-L1 QP per column, which
is not exact to 1e-6; problems beyond MAX_UNKNOWNS are refused (InputError) instead.

The implemented loop: every realization keeps R(1) = I structurally (the delta-hat summer), so the loop
the graph runs is R~ (I + D(z))^-1 with R~(1) = I and D_k = R~(k+1) - A R~(k) - B M(k), k = 1..T (D_1 =
Delta(1) + A Delta(0), D_k = Delta(k) beyond); it is internally stable iff that Delta loop is, whose
spectral radius the health pass computes exactly from the graph's gains (linalg/companion.py, as realizations/health.py reads it)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError, MesocircuitError, SolverError
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.diagnosis import Relaxation
from mesocircuit.synthesis.problem_checks import check_rob_coeff  # noqa: F401 - public here too

__all__ = ["ApproxLocality", "check_rob_coeff", "check_approx_size", "check_approx_estimate", "solve_approx_local",
           "relaxed_problem", "RelaxedProblem", "approx_result",
           "delta_elements", "stacked_inf_norm", "implemented_delta_loop", "approx_remedy", "designed_response",
           "ApproxRemedy", "MAX_UNKNOWNS", "DIAGNOSE_MAX_UNKNOWNS", "DIAGNOSE_ROB_COEFFS"]

# one Clarabel problem of about this many unknowns (map entries plus Delta bounds): measured, a 104-node ring
# at d = 1, T = 20 (20,072 unknowns) solves in 4.4 s on a loaded 2-core machine (an 8-node one in 0.1 s)
MAX_UNKNOWNS = 20_000
# the infeasibility diagnosis tries approximate localization only up to this size (well under a second)
DIAGNOSE_MAX_UNKNOWNS = 4_000
# and these rob_coeff values, mildest first (the first whose implemented loop is stable is proposed)
DIAGNOSE_ROB_COEFFS = (1e2, 1e3, 1e4)
_TOL = 1e-10      # Clarabel's gap and feasibility tolerances


@dataclass(frozen=True)
class ApproxLocality:
    """What approximate localization achieved. `gamma`: the solver's bound; `delta_norm`: the largest row sum
    of |[Delta(0) .. Delta(T)]| the returned maps carry (equal to gamma at the optimum, to the solver's
    accuracy); `objective`: h2 + rob_coeff * delta_norm (SLSpy's objective value); `loop_delta_norm`: the same
    norm of the implemented loop's [D_1 .. D_T] (R(1) = I); `loop_radius`: rho of that Delta loop, the
    implemented closed loop's spectral radius (stable iff < 1), with its bracket and method in `loop_note`."""

    rob_coeff: float
    gamma: float
    delta_norm: float
    objective: float
    loop_delta_norm: float
    loop_radius: float
    loop_bounds: tuple
    loop_note: str
    localized: bool = True   # False: no locality (robust SLS alone, SLSpy's SLS_Cons_Robust)

    @property
    def form(self) -> str:
        """"approximate localization" (SLSpy's SLS_Cons_ApproxdLocalized) or "robust SLS" (SLS_Cons_Robust)."""
        return "approximate localization" if self.localized else "robust SLS"

    @property
    def stable(self) -> bool | None:
        if self.loop_bounds[1] < 1.0 - 1e-9:
            return True
        return False if self.loop_bounds[0] >= 1.0 - 1e-9 else None

    @property
    def summary(self) -> str:
        verdict = {True: "stable", False: "NOT stable", None: "undecided"}[self.stable]
        return (f"{self.form}, rob_coeff {self.rob_coeff:g}: gamma = {self.gamma:.4g} (the maps' "
                f"||[Delta(0) .. Delta(T)]||_inf = {self.delta_norm:.4g}, objective H2 + rob_coeff gamma = "
                f"{self.objective:.6g}); the implemented Delta loop (R(1) = I) has ||D||_inf = "
                f"{self.loop_delta_norm:.4g} and spectral radius {self.loop_radius:.4f} ({verdict})")

    def to_dict(self) -> dict:
        return {"form": self.form, "rob_coeff": self.rob_coeff, "gamma": self.gamma, "delta_norm": self.delta_norm,
                "delta_norm_kind": "largest row sum of |[Delta(0) .. Delta(T)]|", "objective": self.objective,
                "loop_delta_norm": self.loop_delta_norm, "loop_radius": self.loop_radius,
                "loop_lower": self.loop_bounds[0], "loop_upper": self.loop_bounds[1], "loop_stable": self.stable,
                "loop_note": self.loop_note}


def check_approx_size(locals_) -> int:
    """The unknowns of the monolithic problem (maps entries plus one bound per Delta entry); InputError above
    MAX_UNKNOWNS."""
    unknowns = sum(c.H.shape[0] + c.C.shape[0] for c in locals_)
    if unknowns > MAX_UNKNOWNS:
        raise InputError(f"approx_locality: this problem has {unknowns:,} unknowns, above the {MAX_UNKNOWNS:,} one "
                         f"cvxpy/Clarabel solve handles in seconds (the Delta row sums couple the columns, so it "
                         f"cannot be split column by column); lower the locality or the horizon, use a smaller "
                         f"network, or drop approx_locality")
    return unknowns


def check_approx_estimate(n_states: int, horizon: int) -> None:
    """The same refusal as check_approx_size, by estimate before any column is assembled: every column holds
    at least R(k)[j, j] for k = 2..T (hop 0 is always within the support), so the problem has at least
    n (T - 1) unknowns."""
    least = int(n_states) * max(0, int(horizon) - 1)
    if least > MAX_UNKNOWNS:
        raise InputError(f"approx_locality: this problem has at least {least:,} unknowns ({n_states:,} states x "
                         f"{max(0, int(horizon) - 1)} steps), above the {MAX_UNKNOWNS:,} one cvxpy/Clarabel solve "
                         f"handles in seconds (the Delta row sums couple the columns, so it cannot be split column "
                         f"by column); use a smaller network, shorten the horizon, or drop approx_locality")


# ------------------------------------------------------------------ the problem

@dataclass(frozen=True, eq=False)
class RelaxedProblem:
    """The relaxed problem's cvxpy pieces (rfd.py adds its group penalty to `objective`): unknowns `z` (the map
    entries of `locals_`, in order), `gamma`, the `constraints` and the objective H2 + rob_coeff gamma."""

    z: object
    gamma: object
    delta_entries: int
    locals_: list
    H: sp.csc_array
    objective: object
    constraints: list


def relaxed_problem(ctx, columns, plant, problem) -> RelaxedProblem:
    """The recursion relaxed by Delta, every column at once (the equation k = T, A R(T) + B M(T) = -Delta(T), is
    always assembled; FIR: Delta(T) = 0 exactly), as cvxpy expressions."""
    import cvxpy as cp

    from mesocircuit.synthesis.columns import assemble_column

    check_approx_estimate(plant.n_states, problem.T)   # before the columns are assembled
    ctx = replace(ctx, fir=True)     # the equation k = T (A R(T) + B M(T) = -Delta(T)) is always assembled
    locals_ = [assemble_column(ctx, int(j)) for j in columns]
    check_approx_size(locals_)
    H = sp.block_diag([sp.csr_array(c.H) for c in locals_], format="csc")
    C = sp.csr_array(sp.block_diag([sp.csr_array(c.C) for c in locals_], format="csr"))
    b = np.concatenate([c.b for c in locals_])
    eq_k = np.concatenate([c.eq_k for c in locals_])
    eq_row = np.concatenate([c.eq_row for c in locals_])
    hard = (eq_k == problem.T) & bool(problem.fir)          # FIR: Delta(T) = 0 exactly
    soft = ~hard
    z = cp.Variable(H.shape[0])
    t = cp.Variable(int(soft.sum()))
    gamma = cp.Variable()
    Cs, bs = C[np.flatnonzero(soft)], b[soft]
    rows = sp.csr_array((np.ones(t.size), (eq_row[soft], np.arange(t.size))), shape=(plant.n_states, t.size))
    cons = [Cs @ z - bs <= t, bs - Cs @ z <= t, rows @ t <= gamma]
    if hard.any():
        cons.append(C[np.flatnonzero(hard)] @ z == b[hard])
    objective = 0.5 * cp.quad_form(z, cp.psd_wrap(H)) + problem.approx_locality * gamma
    return RelaxedProblem(z=z, gamma=gamma, delta_entries=int(t.size), locals_=locals_, H=H, objective=objective,
                          constraints=cons)


def solve_approx_local(ctx, columns, plant, problem):
    """One Clarabel solve of every column with the recursion relaxed by Delta; returns (triplets, status,
    solver name, notes, gamma), triplets as solve.py's monolithic solver gives them."""
    import warnings

    import cvxpy as cp

    relaxed = relaxed_problem(ctx, columns, plant, problem)
    z, gamma, locals_, H = relaxed.z, relaxed.gamma, relaxed.locals_, relaxed.H
    prob = cp.Problem(cp.Minimize(relaxed.objective), relaxed.constraints)
    try:
        with warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
            warnings.simplefilter("always")
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=_TOL, tol_gap_rel=_TOL, tol_feas=_TOL, max_iter=500)
    except cp.error.SolverError as exc:
        raise SolverError(f"Clarabel failed on the approximate-localization problem: {exc}",
                          status="solver_error") from None
    status = str(prob.status)
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or z.value is None:
        raise SolverError(f"the approximate-localization problem was not solved (cvxpy status {status})", status=status)
    form = "approximate localization" if np.isfinite(problem.radius(np.arange(problem.T + 1)).max()) else "robust SLS"
    notes = [f"{form}: one cvxpy/Clarabel solve of {len(locals_)} columns "
             f"({H.shape[0]:,} map entries, {relaxed.delta_entries:,} Delta entries; rob_coeff {problem.approx_locality:g})"]
    if status != cp.OPTIMAL:
        notes.append(f"cvxpy/Clarabel status: {status} (the solver stopped short of its {_TOL:g} accuracy)")
    notes.extend(f"cvxpy: {m}" for m in dict.fromkeys(str(w.message).strip().split("\n")[0] for w in caught))
    triplets = (np.concatenate([c.var_kind for c in locals_]), np.concatenate([c.var_k for c in locals_]),
                np.concatenate([c.var_row for c in locals_]),
                np.concatenate([np.full(c.H.shape[0], c.column) for c in locals_]), np.asarray(z.value, float))
    return triplets, status, "cvxpy-clarabel", notes, float(gamma.value)


# ------------------------------------------------------------------ what it achieved

def delta_elements(plant, R, M) -> list:
    """Delta(0) .. Delta(T) of maps R, M (CSR, k = 0..T): R(k+1) - A R(k) - B M(k) - I [k = 0], R(T+1) = 0."""
    T = len(R) - 1
    n = plant.n_states
    out = []
    for k in range(T + 1):
        nxt = R[k + 1] if k < T else sp.csr_array((n, n))
        d = nxt - plant.A @ R[k] - plant.B @ M[k]
        out.append(sp.csr_array(d - sp.identity(n, format="csr") if k == 0 else d))
    return out


def stacked_inf_norm(elements) -> float:
    """||[E_0 E_1 ..]||_inf: the largest row sum of |E_k| over every k and column (SLSpy's norm of Delta)."""
    total = sum(np.asarray(abs(e).sum(axis=1)).ravel() for e in elements)
    return float(np.max(total, initial=0.0))


def implemented_delta_loop(plant, R, M):
    """(D_1 .. D_T, SpectralRadius) of the loop every realization implements (R(1) = I structurally):
    the companion radius of psi = (I + sum_k D_k z^-k)^-1 w (linalg/companion.py, as the health pass)."""
    from mesocircuit.linalg.companion import companion_radius_of, feasibility_defects

    D = feasibility_defects(plant.A, plant.B, list(R), list(M), len(R) - 1)
    return D, companion_radius_of(D, plant=plant)


def approx_result(plant, problem, R, M, gamma: float, h2: float) -> ApproxLocality:
    """The ApproxLocality of solved maps."""
    norm = stacked_inf_norm(delta_elements(plant, R, M))
    D, rho = implemented_delta_loop(plant, R, M)
    return ApproxLocality(rob_coeff=float(problem.approx_locality), gamma=float(gamma), delta_norm=norm,
                          objective=float(h2 + problem.approx_locality * norm), loop_delta_norm=stacked_inf_norm(D),
                          loop_radius=float(rho.value), loop_bounds=(float(rho.lower), float(rho.upper)),
                          loop_note=rho.note, localized=bool(np.isfinite(problem.radius(np.arange(problem.T + 1)).max())))


def designed_response(maps, real):
    """(R, M) the compiled graph must reproduce for k <= T: the maps themselves when they meet the recursion
    (every design but these), else the realization's maps-level response with every gain (R~ (I + D)^-1,
    M (I + D)^-1): approximate-localization maps are not a closed-loop response, the controller they define is
    what is compiled, and the tolerance's price and the realization check measure the graph against it."""
    if not getattr(maps, "off_recursion", False):
        return maps.R, maps.M
    T = maps.horizon
    X, U = [[] for _ in range(T + 1)], [[] for _ in range(T + 1)]
    for _, _, Xb, Ub in real.response_of(maps.plant.A, maps.plant.B, maps.R, maps.M, maps.K, T):
        for k in range(T + 1):
            X[k].append(Xb[k])
            U[k].append(Ub[k])
    return (tuple(sp.csr_array(sp.vstack(x, format="csr").T) for x in X),
            tuple(sp.csr_array(sp.vstack(u, format="csr").T) for u in U))


# ------------------------------------------------------------------ the remedy the diagnosis proposes

def approx_remedy(plant, problem, synthesize) -> tuple:
    """`synthesize`: the solver (solve.synthesize, handed in by solve.py so that this module imports no path
    back to it). Relaxations of an infeasible exact SLS problem by approximate localization, mildest rob_coeff first, up
    to the first whose implemented loop is checked stable (solved, rho of the Delta loop < 1); () when it does
    not apply (not SLS with the H2 objective, already approximate) or the problem is above DIAGNOSE_MAX_UNKNOWNS (kept cheap)."""
    if problem.method != Method.SLS or problem.approx_locality is not None or problem.objective != "h2" or problem.l1_weight:
        return ()
    tried = []
    for rob in DIAGNOSE_ROB_COEFFS:
        relaxed = problem.replace(approx_locality=rob)
        if plant.n_states > DIAGNOSE_MAX_UNKNOWNS or _unknowns(plant, relaxed) > DIAGNOSE_MAX_UNKNOWNS:
            return ()
        try:
            maps = synthesize(plant, relaxed)
        except MesocircuitError as exc:   # a solver failure, or a plant no controller stabilizes (the LQR reference)
            tried.append(_remedy(rob, False, f"not solved: {str(exc).splitlines()[0]}"))
            break
        a = maps.approx
        ok = a.stable is True
        # (the explanation groups failed tries by splitting labels at " = ": a failure's detail has none)
        tried.append(_remedy(rob, ok, f"gamma = {a.gamma:.3g}, implemented loop rho = {a.loop_radius:.4g}" if ok else
                                      f"gamma {a.gamma:.3g}, implemented loop rho {a.loop_radius:.4g}: not stable"))
        if ok:
            break
    return tuple(tried)


def _unknowns(plant, problem) -> int:
    """An upper bound on the approximate problem's unknowns from the supports alone (no assembly): per
    column, T + 1 steps of the states and actuators within r_max + 1 hops, the states twice (map entries
    and Delta rows)."""
    from mesocircuit.synthesis.hops import locality_hops

    rmax = float(problem.radius(np.arange(problem.T + 1)).max())
    near = locality_hops(plant, problem.directed, None if not np.isfinite(rmax) else int(rmax) + 1)
    near = near.astype(bool).astype(float)
    states = near @ np.bincount(plant.state_node, minlength=plant.n_nodes).astype(float)
    acts = near @ np.bincount(plant.actuator_node, minlength=plant.n_nodes).astype(float)
    return int((problem.T + 1) * np.sum(2 * states[plant.state_node] + acts[plant.state_node]))


@dataclass(frozen=True)
class ApproxRemedy(Relaxation):
    """A diagnosis relaxation that is approximate localization: `value` is rob_coeff, `feasible` means solved
    with a stable implemented loop (the remedy text says "checked: stable")."""

    checked = "stable"

    @property
    def label(self) -> str:
        return (f"approximate localization with rob_coeff {self.value:g} (--approx-locality {self.value:g}): "
                f"{self.detail}")


def _remedy(rob: float, ok: bool, detail: str) -> ApproxRemedy:
    return ApproxRemedy("approx_locality", float(rob), ok, detail)
