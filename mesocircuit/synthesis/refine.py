"""Controller refinement (two-step SLS; J. S. Li and D. Ho, "Separating Controller Design from Closed
Loop Design", arXiv 2006.05040): keep the closed loop R, M that a synthesis returned, and look for a
different, cheaper controller (Rc, Mc) of order Tc that implements (nearly) the same closed loop.

The controller (Rc, Mc), Rc(1) = I, is realized as any SLS controller (conventions §4):
x_hat(t) = sum_{k>=2} Rc(k) delta_hat(t+1-k), u(t) = sum_{k>=1} Mc(k) delta_hat(t+1-k). With its own
achievability residual Phi(z) = (zI - A) Rc - B Mc = I + sum_k Delta_c(k) z^-k the loop it closes is
Rc Phi^-1, Mc Phi^-1, so it implements R, M exactly when R Phi = Rc and M Phi = Mc (a convolution
identity, linear in (Rc, Mc): F [Rc(2..Tc); Mc(1..Tc)] = G). Refinement minimizes

    sparsity(Rc, Mc) + equation_weight * ||F X - G||_F + stability_weight * ||[Delta_c(1) .. Delta_c(Tc)]||_inf

over (Rc, Mc) on a support of its own (locality, speed, delays as any synthesis). The implemented
loop is internally stable iff the block companion of the Delta_c(k) has spectral radius < 1 (the
same companion the health pass reads from a compiled graph).

Sparsity objectives: "l1" (the SLS L1 norm, max_k of the largest row sum of Rc(k) and of Mc(k)),
"eps1" (element-wise l1, the sum of |entries|), "group" (a nested group norm per reader node i and
source node j: for every lag k0, the 2-norm of all Rc(k)[i, j], Mc(k)[i, j] with k >= k0, summed;
it removes whole communication links (k0 = 1) and shortens delay lines (memory columns)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError, SolverError
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.maps import ClosedLoopMaps, feasibility_residuals
from mesocircuit.synthesis.hops import node_hops as plant_hops
from mesocircuit.synthesis.refine_equation import Unknowns, compress_equation, controller_equation, free_entries, phi_map
from mesocircuit.synthesis.weights import weight_matrices

__all__ = ["RefineProblem", "RefineRecord", "REFINE_OBJECTIVES", "refine_controller",
           "controller_closed_loop", "internal_radius", "MAX_REFINE_UNKNOWNS"]

REFINE_OBJECTIVES = ("l1", "eps1", "group")
# one cvxpy problem holds every unknown of (Rc, Mc) and the convolution with the step-1 maps
MAX_REFINE_UNKNOWNS = 60_000
_MAX_ORDER = 512
# relative size below which an entry of the solved (Rc, Mc) is the solver's round-off of a zero (Clarabel's
# default accuracy is 1e-8)
SOLVER_ZERO = 1e-8


@dataclass(frozen=True)
class RefineProblem:
    """Step 2 of two-step SLS: what controller to look for, for a synthesized closed loop.

    The controller (Rc, Mc), Rc(1) = I, of order Tc minimizes a sparsity objective, plus the weighted
    equation error ||F [Rc(2..Tc); Mc] - G||_F (how far the loop it closes is from the synthesized
    one), plus the weighted stability term ||[Delta_c(1) .. Delta_c(Tc)]||_inf of its own
    achievability residual, on a support of its own (the same rule as a synthesis, conventions
    section 3; the target's sensing delay applies too).

    Parameters
    ----------
    order : int
        The controller's order Tc, 1..512 (may be far below the target's horizon T).
    objective : {"l1", "eps1", "group"}, default "l1"
        "l1": the SLS L1 norm (max over k of the largest row sum of Rc(k) and of Mc(k)); "eps1": the
        sum of the entries' magnitudes; "group": for each reader node, source node and first lag, the 2-norm of the
        entries from that lag on, summed (removes whole links and shortens delay lines).
    equation_weight : float, default 1.0
        w_eq > 0 (up to 1e8).
    stability_weight : float, default 1.0
        w_stab >= 0 (up to 1e8).
    locality : int, optional
        The controller's locality d in hops (None: no bound).
    comm_speed : float, optional
        Its communication speed c in hops per step (None: instantaneous).
    act_delay : int, default 0
        The toolboxes' actuation delay a in steps.

    Attributes
    ----------
    order, objective, equation_weight, stability_weight, locality, comm_speed, act_delay
        As given.

    Raises
    ------
    TypeError
        An order that is not an integer, or a weight that is not a number.
    InputError
        An order outside 1..512, an unknown objective, or a weight out of range.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> mc.RefineProblem(order=2, objective="group", locality=2, comm_speed=1).order
    2
    """

    order: int
    objective: str = "l1"
    equation_weight: float = 1.0
    stability_weight: float = 1.0
    locality: int | None = None
    comm_speed: float | None = None
    act_delay: int = 0

    def __post_init__(self):
        if isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer)):
            raise TypeError(f"refine order must be an integer, got {type(self.order).__name__}")
        if not 1 <= int(self.order) <= _MAX_ORDER:
            raise InputError(f"refine order Tc = {self.order} is outside 1..{_MAX_ORDER}; try Tc between 2 and "
                             f"the target's horizon")
        if self.objective not in REFINE_OBJECTIVES:
            raise InputError(f"refine objective {self.objective!r} is not one of {', '.join(REFINE_OBJECTIVES)}")
        for name, low in (("equation_weight", 0.0), ("stability_weight", 0.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise TypeError(f"refine {name} must be a number, got {type(value).__name__}")
            if not (math.isfinite(value) and low <= value <= 1e8):
                raise InputError(f"refine {name} = {value} is outside [0, 1e8]")
        if not self.equation_weight > 0:
            raise InputError("refine equation_weight must be > 0: with 0 nothing ties the controller to the "
                             "closed loop (the sparsest controller is zero)")


@dataclass(frozen=True, eq=False)
class RefineRecord:
    """What refinement did. `target`: the step-1 ClosedLoopMaps; `objective_value`: the sparsity term
    at the optimum; `equation_error`: ||F X - G||_F; `stability_term`: ||[Delta_c(1..Tc)]||_inf;
    `internal_radius`: spectral radius of the implemented loop (None when too large to compute here;
    the compiled graph's health pass gives it at any size); `max_miss`: the largest |entry| of the
    implemented closed loop minus the target maps (over `steps_compared` steps, targets zero after T);
    `l1_norm`: sum_k ||[Rc(k); Mc(k)]||_1 (largest column sum), as the seed author's toolbox prints it;
    `implemented_cost`: infinite-horizon H2 of the implemented loop (inf when unstable)."""

    problem: RefineProblem
    target: ClosedLoopMaps
    objective_value: float
    equation_error: float
    stability_term: float
    internal_radius: float | None
    max_miss: float
    steps_compared: int
    l1_norm: float
    implemented_cost: float
    solver_status: str

    def to_dict(self) -> dict:
        """The report JSON's refine block."""
        p, t = self.problem, self.target
        return {"order": int(p.order), "objective": p.objective, "equation_weight": float(p.equation_weight),
                "stability_weight": float(p.stability_weight),
                "locality": None if p.locality is None else int(p.locality),
                "comm_speed": None if p.comm_speed is None else float(p.comm_speed),
                "objective_value": self.objective_value, "equation_error": self.equation_error,
                "stability_term": self.stability_term, "internal_radius": self.internal_radius,
                "max_miss": self.max_miss, "steps_compared": int(self.steps_compared), "l1_norm": self.l1_norm,
                "implemented_cost": self.implemented_cost, "target_horizon": int(t.horizon),
                "target_h2": float(t.h2_cost), "target_normalized": t.normalized_cost,
                "solver_status": self.solver_status}

    @property
    def summary(self) -> str:
        rho = "n/a" if self.internal_radius is None else f"{self.internal_radius:.4f}"
        return (f"refined controller: order Tc = {self.problem.order} (target T = {self.target.horizon}), "
                f"{self.problem.objective} {self.objective_value:.6g}, equation error {self.equation_error:.3g}, "
                f"implemented loop rho = {rho}, largest miss against the target maps {self.max_miss:.3g}")


def _support_problem(target: ClosedLoopMaps, refine: RefineProblem):
    return target.problem.replace(horizon=int(refine.order), locality=refine.locality,
                                  comm_speed=refine.comm_speed, act_delay=refine.act_delay, fir=False,
                                  objective="h2", l1_weight=0.0, approx_locality=None, rfd=None)


def _lift(node_hops, rows, cols) -> sp.csr_array:
    table = sp.csr_array(node_hops[rows][:, cols])
    table.sort_indices()
    return table


def controller_closed_loop(plant, Rc, Mc, steps: int):
    """x(t), u(t) (lists of dense n x n and m x n arrays, t = 0..steps) for w(0) = e_j, all j at once,
    of the controller (Rc, Mc) realized as in conventions §4 and run with the plant."""
    n = plant.n_states
    A, B = sp.csr_array(plant.A), sp.csr_array(plant.B)
    Tc = len(Rc) - 1
    hist = []                       # delta_hat(t), delta_hat(t-1), ... (newest first)
    x = np.zeros((n, n))
    X, U = [], []
    for t in range(steps + 1):
        xhat = np.zeros((n, n))
        for k in range(2, Tc + 1):
            if k - 2 < len(hist):
                xhat += Rc[k] @ hist[k - 2]
        delta = x - xhat
        hist.insert(0, delta)
        del hist[Tc:]
        u = np.zeros((plant.n_inputs, n))
        for k in range(1, Tc + 1):
            if k - 1 < len(hist):
                u += Mc[k] @ hist[k - 1]
        X.append(x)
        U.append(u)
        x = A @ x + B @ u + (np.eye(n) if t == 0 else 0.0)
    return X, U


def internal_radius(plant, Rc, Mc, limit: int = 3000) -> float | None:
    """Spectral radius of the implemented loop: the block companion of Delta_c(1..Tc) (conventions §7)."""
    n, Tc = plant.n_states, len(Rc) - 1
    if n * Tc > limit:
        return None
    A, B = plant.A, plant.B
    D = [sp.csr_array((Rc[k + 1] if k < Tc else sp.csr_array((n, n))) - A @ Rc[k] - B @ Mc[k]).toarray()
         for k in range(1, Tc + 1)]
    if all(not d.any() for d in D):
        return 0.0
    comp = np.zeros((n * Tc, n * Tc))
    comp[:n, :] = -np.hstack(D)
    comp[n:, :-n] = np.eye(n * (Tc - 1)) if Tc > 1 else comp[n:, :-n]
    return float(np.max(np.abs(np.linalg.eigvals(comp))))


def _implemented_cost(plant, Rc, Mc, Q, Ru, radius, max_steps: int = 20000):
    """Infinite-horizon H2 of the implemented loop, summed until the response has decayed."""
    if radius is not None and radius >= 1.0:
        return math.inf, None
    Tc = len(Rc) - 1
    steps = max(4 * Tc, 200)
    if radius is not None and radius > 0:
        steps = min(max_steps, max(steps, int(math.ceil(40.0 / max(-math.log(radius), 1e-6)))))
    X, U = controller_closed_loop(plant, Rc, Mc, steps)
    Qd, Rd = Q.toarray(), Ru.toarray()
    cost = sum(float(np.sum(x * (Qd @ x))) + float(np.sum(u * (Rd @ u))) for x, u in zip(X, U))
    tail = max(np.abs(X[-1]).max(initial=0.0), np.abs(U[-1]).max(initial=0.0))
    if not math.isfinite(cost) or tail > 1e-6 * max(1.0, max(np.abs(x).max() for x in X)):
        return math.inf, (X, U)
    return cost, (X, U)


def _row_sum_max(expr_abs, groups: np.ndarray, count: int, const: np.ndarray | None = None):
    import cvxpy as cp

    S = sp.csr_array((np.ones(groups.size), (groups, np.arange(groups.size))), shape=(count, groups.size))
    total = S @ expr_abs
    return cp.max(total if const is None else total + const)


def _sparsity(refine: RefineProblem, v, unk: Unknowns, maps: ClosedLoopMaps):
    import cvxpy as cp

    plant = maps.plant
    n, m, Tc = plant.n_states, plant.n_inputs, maps.horizon
    if refine.objective == "eps1":
        return cp.sum(cp.abs(v)) + n                              # + |Rc(1)| = n
    if refine.objective == "l1":
        # max_k max(largest row sum of Rc(k), of Mc(k)); Rc(1) = I has row sums 1
        height = n + m
        group = (unk.k - 1) * height + np.where(unk.block == 0, unk.row, n + unk.row)
        const = np.zeros(Tc * height)
        const[:n] = 1.0
        return _row_sum_max(cp.abs(v), group, Tc * height, const)
    # "group": per (reader node, source node, first lag k0), the 2-norm of the entries with k >= k0
    reader = np.empty(unk.size, dtype=np.int64)
    isR = unk.block == 0
    reader[isR] = plant.state_node[unk.row[isR]]
    reader[~isR] = plant.actuator_node[unk.row[~isR]]
    source = plant.state_node[unk.col]
    pair = reader * plant.n_nodes + source
    pairs, pair_id = np.unique(pair, return_inverse=True)
    rows, cols = [], []
    for k0 in range(1, Tc + 1):
        sel = np.flatnonzero(unk.k >= k0)
        rows.append(pair_id[sel] * Tc + (k0 - 1))
        cols.append(sel)
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    order = np.lexsort((cols, rows))
    rows, cols = rows[order], cols[order]
    used, group = np.unique(rows, return_inverse=True)
    counts = np.bincount(group)
    width = int(counts.max(initial=1))
    slot = np.arange(rows.size) - np.r_[0, np.cumsum(counts)[:-1]][group]
    pad = sp.csr_array((np.ones(rows.size), (group * width + slot, cols)), shape=(used.size * width, unk.size))
    return cp.sum(cp.norm(cp.reshape(pad @ v, (used.size, width), order="C"), 2, axis=1))


def refine_controller(target: ClosedLoopMaps, refine: RefineProblem) -> ClosedLoopMaps:
    """A cheaper controller for the closed loop `target` synthesized (two-step SLS).

    Parameters
    ----------
    target : ClosedLoopMaps
        State-feedback SLS maps R, M of horizon T (step 1).
    refine : RefineProblem
        The controller's order, objective, weights and support.

    Returns
    -------
    ClosedLoopMaps
        The controller maps as ``R``, ``M`` (horizon Tc, R(1) = I; solver round-off zeros set to
        zero), compiled like any SLS maps; ``refine`` holds a RefineRecord (the target, the
        objective's value, the equation error, the stability term, the implemented loop's radius
        and largest miss against the target); ``h2_cost`` is the implemented loop's
        infinite-horizon H2, so ``normalized_cost`` is the implemented cost over LQR's.

    Raises
    ------
    TypeError
        `target` is not ClosedLoopMaps or `refine` not a RefineProblem.
    InputError
        The target is not state-feedback SLS, or the problem has more than MAX_REFINE_UNKNOWNS unknowns.
    SolverError
        The convex program did not solve.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> spec = mc.load_spec(mc.example_path("paper_ring.toml"))
    >>> maps = mc.synthesize(spec.plant, spec.problem, spec.settings)
    >>> small = mc.refine_controller(maps, mc.RefineProblem(order=2, locality=2, comm_speed=1))
    >>> small.horizon, small.refine.internal_radius < 1
    (2, True)
    >>> round(small.normalized_cost, 3) == round(maps.normalized_cost, 3)
    True
    """
    import cvxpy as cp

    _check_arguments(target, refine)
    plant = target.plant
    problem = _support_problem(target, refine)
    Tc = problem.horizon
    radius = problem.radius(np.arange(Tc + 1))
    rmax = radius.max()
    node_hops = plant_hops(plant, rmax if np.isfinite(rmax) else None)
    shell = replace(target, problem=problem, R=(None,) * (Tc + 1), M=(None,) * (Tc + 1),
                    state_hops=_lift(node_hops, plant.state_node, plant.state_node),
                    actuator_hops=_lift(node_hops, plant.actuator_node, plant.state_node), radius=radius)
    unk = free_entries(shell)
    if unk.size > MAX_REFINE_UNKNOWNS:
        raise InputError(f"refinement to order {Tc} has {unk.size} unknowns, above the {MAX_REFINE_UNKNOWNS} one "
                         f"convex program holds here; try a lower order or a refine locality")
    F, g = controller_equation(target, unk, Tc)
    P, phi0 = phi_map(plant, unk, Tc)
    n = plant.n_states
    height = (Tc + 1) * n
    # Delta_c(k) = Phi(k+1), k = 1..Tc: rows of Phi below the first block, grouped by state row
    pos = np.arange(n * height)
    tail = (pos % height) >= n
    Dmap, d0 = P[tail], phi0[tail]
    drow = (pos[tail] % height) % n
    keep = (abs(Dmap).sum(axis=1) > 0) | (d0 != 0)
    Dmap, d0, drow = Dmap[keep], d0[keep], drow[keep]
    v = cp.Variable(unk.size)
    Rf, c, r0 = compress_equation(F, g, unk, n)
    equation = cp.norm(cp.hstack([Rf @ v - c, np.array([r0])]), 2)
    objective = _sparsity(refine, v, unk, shell) + refine.equation_weight * equation
    if refine.stability_weight > 0 and drow.size:
        objective = objective + refine.stability_weight * _row_sum_max(cp.abs(Dmap @ v + d0), drow, n)
    prob = cp.Problem(cp.Minimize(objective))
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise SolverError(f"the refinement program did not solve ({exc}); try a lower order or a larger "
                          f"equation_weight") from exc
    if prob.status not in ("optimal", "optimal_inaccurate") or v.value is None:
        raise SolverError(f"the refinement program ended {prob.status}; try a lower order or a larger equation_weight")
    x = np.asarray(v.value, dtype=float)
    # an interior-point optimum holds its zeros only to the solver's accuracy: entries at that level are zero
    # (a sparsity objective's zeros are the point: links and cells that vanish), before anything is measured
    x[np.abs(x) <= SOLVER_ZERO * max(1.0, float(np.abs(x).max(initial=0.0)))] = 0.0
    Rc, Mc = _assemble(plant, unk, x, Tc)
    eq_err = float(np.linalg.norm(F @ x - g))
    stab = float(np.max(np.bincount(drow, weights=np.abs(Dmap @ x + d0), minlength=n))) if drow.size else 0.0
    sparsity = float(_sparsity(refine, cp.Constant(x), unk, shell).value)
    rho, cost, miss, steps, l1 = _measure(target, Rc, Mc)
    record = RefineRecord(problem=refine, target=target, objective_value=sparsity, equation_error=eq_err,
                          stability_term=stab, internal_radius=rho, max_miss=miss, steps_compared=steps,
                          l1_norm=l1, implemented_cost=cost, solver_status=str(prob.status))
    feas, delta = feasibility_residuals(plant, Rc, Mc, fir=False)
    return replace(shell, R=tuple(Rc), M=tuple(Mc), h2_cost=cost, feasibility_residual=feas, residual=delta,
                   solver="cvxpy-clarabel", backend="serial", status=str(prob.status),
                   notes=tuple(target.notes) + (record.summary,), refine=record, approx=None, rfd=None)


def _check_arguments(target, refine) -> None:
    """refine_controller's checks of its arguments: TypeError for the wrong types, InputError unless the
    target is state-feedback SLS."""
    if not isinstance(target, ClosedLoopMaps):
        raise TypeError(f"refine_controller needs ClosedLoopMaps, got {type(target).__name__}")
    if not isinstance(refine, RefineProblem):
        raise TypeError(f"refine_controller needs a RefineProblem, got {type(refine).__name__}")
    if target.method != Method.SLS:
        raise InputError(f"controller refinement starts from state-feedback SLS maps; these are {target.method} "
                         f"(synthesize with method 'sls' first)")


def _measure(target: ClosedLoopMaps, Rc, Mc):
    """What the controller (Rc, Mc) does with the plant: its loop's spectral radius, infinite-horizon H2,
    largest miss against the target maps (over T + Tc + 20 steps, the target zero after T), the steps
    compared and the toolbox's L1 norm sum_k ||[Rc(k); Mc(k)]||_1."""
    plant, Tc = target.plant, len(Rc) - 1
    Q, Ru = weight_matrices(plant, target.problem)
    rho = internal_radius(plant, Rc, Mc)
    cost, loop = _implemented_cost(plant, Rc, Mc, Q, Ru, rho)
    steps = target.horizon + Tc + 20
    if loop is None or len(loop[0]) <= steps:
        loop = controller_closed_loop(plant, Rc, Mc, steps)
    X, U = loop
    miss = 0.0
    for t in range(min(len(X), steps + 1)):
        r_t = target.R[t].toarray() if t <= target.horizon else 0.0
        m_t = target.M[t].toarray() if t <= target.horizon else 0.0
        miss = max(miss, float(np.abs(X[t] - r_t).max()), float(np.abs(U[t] - m_t).max()))
    l1 = sum(float(np.abs(sp.vstack([Rc[k], Mc[k]]).toarray()).sum(axis=0).max(initial=0.0))
             for k in range(1, Tc + 1))
    return rho, cost, miss, steps, l1


def _assemble(plant, unk: Unknowns, x: np.ndarray, Tc: int):
    n, m = plant.n_states, plant.n_inputs
    Rc = [sp.csr_array((n, n)), sp.identity(n, format="csr")]
    Mc = [sp.csr_array((m, n))]
    for k in range(2, Tc + 1):
        sel = (unk.block == 0) & (unk.k == k)
        Rc.append(sp.csr_array((x[sel], (unk.row[sel], unk.col[sel])), shape=(n, n)))
    for k in range(1, Tc + 1):
        sel = (unk.block == 1) & (unk.k == k)
        Mc.append(sp.csr_array((x[sel], (unk.row[sel], unk.col[sel])), shape=(m, n)))
    return [sp.csr_array(r) for r in Rc], [sp.csr_array(mm) for mm in Mc]
