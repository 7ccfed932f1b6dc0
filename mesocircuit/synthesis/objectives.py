"""The synthesis objectives: H2 (the default, solved column by column), the H-inf and L1 surrogates of
SLSpy's SLS_Obj_HInf / SLS_Obj_L1 and the mixed H2 + mu L1. Owns their names, the weighted response stack
S = [Q^1/2 R(k); R_u^1/2 M(k)] (k side by side) they are norms of, its cvxpy expression for the monolithic
solve (synthesis/solve.py) and the objective's value on solved maps.

H-inf here is the largest singular value of S over k = 1..T (k = 0..T for causal M-Design, whose M(0) acts):
a finite-horizon surrogate, not the H-inf norm of the closed loop. S maps the disturbance history w(t-1), ...,
w(t-T) to the weighted state and input at one instant t, so its norm is the worst-case gain onto one instant:
at most the H-inf norm of the designed (truncated) maps, the maximum over frequency of the largest singular
value of sum_k S(k) z^-k. L1 is the largest row sum of |S| (cvxpy's norm(S, "inf"), SLSpy's SLS_Obj_L1):
the exact peak-to-peak (l-inf to l-inf) gain of the designed maps. Both couple every column of (R, M), so
the column-wise solver, which solves the columns one by one, cannot minimize them."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.scale import check_coefficient

__all__ = ["OBJECTIVES", "OBJECTIVE_TITLES", "MONOLITHIC_MAX_UNKNOWNS", "objective_name", "couples_columns",
           "check_objective", "check_monolithic", "monolithic_tolerance", "cvxpy_objective", "response_stack", "objective_value",
           "objective_note", "weight_sqrt"]

OBJECTIVES = ("h2", "hinf", "l1", "eps1", "one-to-one")   # spec/schema.py writes them out (a test holds them equal)
OBJECTIVE_TITLES = {"h2": "H2", "hinf": "H-inf", "l1": "L1", "h2+l1": "H2 + mu L1", "eps1": "element-wise l1",
                    "one-to-one": "induced 1-to-1"}
# The monolithic cvxpy/Clarabel solve of a coupled objective is refused above this many unknowns (support
# entries of R and M over k). Measured on 2 cores shared with other jobs (load average 4 to 8), the paper's
# ring family (d = 2, c = 1, T = 20, about 144 unknowns per node): H-inf (one semidefinite cone of size
# (n + m) + n T) 0.6 s at 8 nodes (1.2e3 unknowns), 11 s at 16, 23 s at 32, 41 s at 64 (9.2e3); L1 (a
# linear program) 0.2 s at 8, 1.6 s at 16, 5 to 8 s at 32 and 64, 50 s at 128 (1.8e4); a chain of 10
# without locality (FIR, T = 10: 2.0e3 unknowns) 5.3 s for H-inf. So about a minute at each limit.
# Clarabel reaches a 1e-10 gap on these conic programs (H-inf stalls at "optimal_inaccurate" short of 1e-12)
COUPLED_TOLERANCE = 1e-10
MONOLITHIC_MAX_UNKNOWNS = {"hinf": 10_000, "l1": 20_000, "h2+l1": 20_000, "eps1": 20_000, "one-to-one": 20_000}


def objective_name(problem) -> str:
    """"h2", "hinf", "l1" or "h2+l1" (H2 with an L1 term of weight l1_weight > 0)."""
    if problem.objective == "h2" and problem.l1_weight > 0:
        return "h2+l1"
    return problem.objective


def couples_columns(problem) -> bool:
    """Whether the objective couples the columns of (R, M): anything but plain H2."""
    return objective_name(problem) != "h2"


def check_objective(problem) -> None:
    """SynthesisProblem's check of `objective` and `l1_weight` (InputError naming the field)."""
    if problem.objective not in OBJECTIVES:
        raise InputError(f"objective {problem.objective!r} is unknown; choose one of {', '.join(OBJECTIVES)} "
                         f"(\"h2\" with l1_weight mu > 0 is the mixed H2 + mu L1)")
    mu = problem.l1_weight
    if isinstance(mu, bool) or not isinstance(mu, (int, float, np.integer, np.floating)) or not np.isfinite(mu) \
            or mu < 0:
        raise InputError(f"l1_weight must be a finite number >= 0 (mu of the mixed objective H2 + mu L1; 0: plain "
                         f"H2), got {mu!r}")
    check_coefficient("l1_weight mu", float(mu), "the L1 norm of the closed-loop maps")
    if mu > 0 and problem.objective != "h2":
        raise InputError(f"l1_weight mu = {mu:g} adds mu L1 to the H2 objective; objective {problem.objective!r} "
                         f"takes none: set l1_weight = 0 or objective = \"h2\"")
    if problem.method == Method.LQR and couples_columns(problem):
        raise InputError(f"objective {objective_name(problem)!r} needs method 'sls' or 'mdesign': LQR's gain "
                         f"comes from the Riccati equation, which minimizes H2 only")


def check_monolithic(problem, settings, unknowns: int, exact: bool = True) -> None:
    """Refuse a coupled objective the monolithic solve cannot take: the column-wise solver asked for by
    name, or more unknowns than MONOLITHIC_MAX_UNKNOWNS (`exact` False: `unknowns` is a lower bound)."""
    name = objective_name(problem)
    if settings.solver == "columnwise":
        raise InputError(f"solver \"columnwise\" cannot minimize objective {name!r}: it couples the columns of "
                         f"(R, M), which the column-wise solver solves one by one; use solver \"auto\" or "
                         f"\"cvxpy\" (one cvxpy/Clarabel problem)")
    limit = MONOLITHIC_MAX_UNKNOWNS[name]
    if unknowns > limit:
        raise InputError(f"objective {name!r} is solved as one cvxpy/Clarabel problem, and this one has "
                         f"{'' if exact else 'at least '}{unknowns:,} unknowns (support entries of R and M), beyond the {limit:,} it solves in "
                         f"about a minute; shorten the horizon, tighten the locality, or use objective \"h2\" "
                         f"(column-wise, any size)")


def monolithic_tolerance(problem) -> float:
    """Clarabel's gap and feasibility tolerance: 1e-12 for the H2 quadratic program (as before), a
    coupled objective's conic program (H-inf's semidefinite cone above all) stalls short of that."""
    return 1e-12 if not couples_columns(problem) else COUPLED_TOLERANCE


def weight_sqrt(weight: sp.csr_array) -> sp.csr_array:
    """The symmetric PSD square root of Q or R_u (entrywise for a diagonal weight). For L1 the factor
    matters (the row sums of W^1/2 R differ between factors); H-inf and H2 are the same for any factor."""
    diag = weight.diagonal()
    if (weight - sp.diags_array(diag)).count_nonzero() == 0:
        return sp.csr_array(sp.diags_array(np.sqrt(np.maximum(diag, 0.0))))
    vals, vecs = np.linalg.eigh(weight.toarray())
    return sp.csr_array((vecs * np.sqrt(np.maximum(vals, 0.0))) @ vecs.T)


def _first_k(m0_free: bool) -> int:
    return 0 if m0_free else 1   # SLS (and strictly causal M-Design): R(0) = M(0) = 0 add nothing


def _stack_map(locals_, n: int, Q, Ru, T: int, m0_free: bool) -> tuple[sp.csr_array, tuple[int, int]]:
    """G with vec(S) = G z (row-major), z the monolithic solve's unknowns (the columns' variables in order)."""
    k0 = _first_k(m0_free)
    kind = np.concatenate([c.var_kind for c in locals_])
    k = np.concatenate([c.var_k for c in locals_]).astype(np.int64)
    row = np.concatenate([c.var_row for c in locals_]).astype(np.int64)
    col = np.concatenate([np.full(c.var_k.size, c.column, np.int64) for c in locals_])
    W = sp.csc_array(sp.block_diag([weight_sqrt(Q), weight_sqrt(Ru)]))
    rows, cols = W.shape[0], n * (T + 1 - k0)
    stack_row = np.where(kind == 0, row, n + row)
    stack_col = (k - k0) * n + col
    # each unknown feeds column stack_row of W into column stack_col of S
    starts, stops = W.indptr[stack_row], W.indptr[stack_row + 1]
    counts = stops - starts
    var = np.repeat(np.arange(k.size), counts)
    at = np.repeat(starts - np.cumsum(np.r_[0, counts[:-1]]), counts) + np.arange(counts.sum())
    out_row = W.indices[at].astype(np.int64)
    G = sp.csr_array((W.data[at], (out_row * cols + stack_col[var], var)), shape=(rows * cols, k.size))
    return G, (rows, cols)


def cvxpy_objective(problem, z, H, locals_, n: int, Q, Ru, m0_free: bool):
    """The expression the monolithic solve minimizes over its unknowns z (H: the H2 Hessian, 2 Q and 2 R_u
    on the supports, so z' H z / 2 is the H2 cost)."""
    import cvxpy as cp

    name = objective_name(problem)
    if name == "h2":
        return 0.5 * cp.quad_form(z, cp.psd_wrap(H))
    G, shape = _stack_map(locals_, n, Q, Ru, problem.T, m0_free)
    S = cp.reshape(G @ z, shape, order="C")
    if name == "hinf":
        return cp.sigma_max(S)
    if name == "eps1":            # the seed author's toolbox: sum over k of the element-wise l1 norm of S(k)
        return cp.sum(cp.abs(S))
    if name == "one-to-one":      # max over k of the induced 1-to-1 norm (largest column sum) of S(k)
        return cp.norm(S, 1)
    l1 = cp.norm(S, "inf")
    if name == "l1":
        return l1
    return 0.5 * cp.quad_form(z, cp.psd_wrap(H)) + float(problem.l1_weight) * l1


def response_stack(R, M, Q, Ru, m0_free: bool) -> sp.csr_array:
    """S = [Q^1/2 R(k); R_u^1/2 M(k)] for k = 1..T (0..T when M(0) acts) side by side, as CSR."""
    k0 = _first_k(m0_free)
    Qs, Rs = weight_sqrt(Q), weight_sqrt(Ru)
    return sp.csr_array(sp.hstack([sp.vstack([Qs @ R[k], Rs @ M[k]]) for k in range(k0, len(R))]))


def _largest_singular_value(S: sp.csr_array) -> float:
    if min(S.shape) <= 2000:
        small = S @ S.T if S.shape[0] <= S.shape[1] else S.T @ S   # the Gram matrix of the short side
        return float(np.sqrt(max(np.linalg.eigvalsh(small.toarray())[-1], 0.0)))
    from scipy.sparse.linalg import svds

    return float(svds(S, k=1, return_singular_vectors=False)[0])


def objective_value(problem, R, M, Q, Ru, h2: float) -> float:
    """The objective `problem` states, evaluated on the maps (`h2`: their H2 cost, computed already)."""
    name = objective_name(problem)
    if name == "h2":
        return float(h2)
    S = response_stack(R, M, Q, Ru, problem.method == Method.MDESIGN and problem.causal)
    if name == "hinf":
        return _largest_singular_value(S)
    if name == "eps1":
        return float(abs(S).sum())
    if name == "one-to-one":
        return float(abs(S).sum(axis=0).max(initial=0.0))
    l1 = float(abs(S).sum(axis=1).max(initial=0.0))
    return l1 if name == "l1" else float(h2) + float(problem.l1_weight) * l1


def objective_note(problem, value: float) -> str:
    """What the reported objective value is and why it was solved monolithically (a note on the maps)."""
    name = objective_name(problem)
    ks = "0..T" if problem.method == Method.MDESIGN and problem.causal else "1..T"
    what = {"hinf": f"largest singular value of [Q^1/2 R(k); R_u^1/2 M(k)] over k = {ks} side by side (SLSpy's "
                    f"SLS_Obj_HInf): a finite-horizon surrogate, not the H-inf norm of the closed loop",
            "l1": f"largest row sum of |[Q^1/2 R(k); R_u^1/2 M(k)]| over k = {ks} side by side (SLSpy's SLS_Obj_L1)",
            "h2+l1": f"H2 + {problem.l1_weight:g} L1, L1 the largest row sum of |[Q^1/2 R(k); R_u^1/2 M(k)]| over "
                     f"k = {ks}",
            "eps1": f"sum of |entries| of [Q^1/2 R(k); R_u^1/2 M(k)] over k = {ks} (the element-wise l1 norm of the "
                    f"seed author's toolbox)",
            "one-to-one": f"largest column sum of |[Q^1/2 R(k); R_u^1/2 M(k)]| over k = {ks} (the induced 1-to-1 "
                          f"norm, maximized over k, of the seed author's toolbox)"}[name]
    return (f"objective {name} = {value:.6g}: the {what}; solved as one cvxpy/Clarabel problem, since it couples "
            f"the columns the column-wise solver solves one by one; the normalized cost is for H2 only")
