"""Column-wise assembly of the H2 SLS / M-Design problem: column j of (R, M) is the response to a
disturbance at state j and involves only the states within the support radius of j (plus the
boundary rows that must stay zero). Each column is an equality-constrained least-squares problem.

`assemble_column` builds the local problem (variables only on support entries); the column-wise
solver factors its KKT system directly, the monolithic solver hands all columns to cvxpy at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.core.methods import Method
from mesocircuit.linalg.dense_solve import ldl_solvers, psd_solver
from mesocircuit.synthesis.plant import Plant, actuators_of_nodes, states_of_nodes
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["ColumnContext", "LocalColumn", "assemble_column", "solve_column_kkt", "ColumnInfeasible",
           "ColumnNumericalFailure", "feasibility_tolerance", "constraint_scale", "FEASIBILITY_FACTOR"]

_EPS = float(np.finfo(float).eps)
_TINY = float(np.finfo(float).tiny)
# a constraint residual within this many machine epsilons of the problem's scale is round-off
FEASIBILITY_FACTOR = 1e3
# the fast path is trusted when its first refinement step moves z by less than this (relative)
_FAST_PATH_ACCURACY = 1e-11
# an inconsistency is called infeasible only when the kept constraints are better conditioned than this
_DECIDABLE = 1.0 / np.sqrt(np.finfo(float).eps)
# the SVD that decides an ill-conditioned column runs up to this many unknowns or equations (beyond, about a
# minute of LAPACK per column: the column stays undecided, a numerical failure)
SVD_DECISION_LIMIT = 2500


class ColumnInfeasible(Exception):
    """Raised inside a worker when one column's constraints are inconsistent beyond round-off."""

    def __init__(self, column: int, residual: float, tolerance: float = float("nan")):
        super().__init__(f"column {column} infeasible (constraint residual {residual:.3g}, "
                         f"round-off allows {tolerance:.3g})")
        self.column = column
        self.residual = residual
        self.tolerance = tolerance

    def __reduce__(self):  # rebuilt from its fields when it crosses a process boundary
        return ColumnInfeasible, (self.column, self.residual, self.tolerance)


class ColumnNumericalFailure(Exception):
    """Raised inside a worker when a column's numbers leave float64 (overflow, NaN): the plant or the
    weights are ill-scaled; this says nothing about feasibility."""

    def __init__(self, column: int, detail: str):
        super().__init__(f"column {column}: {detail}")
        self.column = column
        self.detail = detail

    def __reduce__(self):
        return ColumnNumericalFailure, (self.column, self.detail)


@dataclass(frozen=True, eq=False)
class ColumnContext:
    """Everything a worker needs to assemble any column; picklable and shared by all columns."""

    A_csr: sp.csr_array
    A_csc: sp.csc_array
    B_csr: sp.csr_array
    B_csc: sp.csc_array
    Q: sp.csr_array
    Ru: sp.csr_array
    state_node: np.ndarray
    node_states: sp.csr_array      # n_nodes x n_states incidence
    node_actuators: sp.csr_array   # n_nodes x n_inputs incidence
    node_hops: sp.csr_array        # node hop table (hop + 1) within the largest support radius
    radius_R: np.ndarray           # radius of R(k), k = 0..T
    radius_M: np.ndarray           # radius of M(k), k = 0..T
    T: int
    fir: bool
    m0_free: bool                  # M-Design (causal): M(0) is a decision variable
    problem: SynthesisProblem | None = None   # for the sensing-delay rule on M (None: s = 0)
    layout: object = None          # batched.BallLayout when columns are solved in same-shape batches

    @classmethod
    def build(cls, plant: Plant, problem: SynthesisProblem, node_hops: sp.csr_array,
              Q: sp.csr_array, Ru: sp.csr_array) -> "ColumnContext":
        T = problem.T
        radius = problem.radius(np.arange(T + 1))
        m0_free = problem.method == Method.MDESIGN and problem.causal
        radius_M = radius.copy()
        if not m0_free:
            radius_M[0] = -1.0  # M(0) = 0: nothing allowed
        return cls(
            A_csr=plant.A, A_csc=sp.csc_array(plant.A), B_csr=plant.B, B_csc=sp.csc_array(plant.B),
            Q=Q, Ru=Ru, state_node=plant.state_node,
            node_states=states_of_nodes(plant), node_actuators=actuators_of_nodes(plant),
            node_hops=node_hops, radius_R=radius, radius_M=radius_M, T=T, fir=problem.fir, m0_free=m0_free,
            problem=problem if problem.sense_delay else None,
        )


@dataclass
class LocalColumn:
    """The local problem of one column: minimize z' H z / 2 subject to C z = b, with z stacking
    r_k (k = 1..T) on their supports and m_k (k = k0..T) on theirs."""

    column: int
    H: np.ndarray
    C: np.ndarray
    b: np.ndarray
    var_kind: np.ndarray   # 0 = R entry, 1 = M entry
    var_k: np.ndarray
    var_row: np.ndarray    # global state index (R) or actuator index (M)
    eq_k: np.ndarray | None = None     # equation of each row of C: k of R(k+1) = A R(k) + B M(k) (k = T: FIR)
    eq_row: np.ndarray | None = None   # and its global state index (approx_local.py bounds them by row)


def _gather(incidence: sp.csr_array, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices (states or actuators) living at `nodes`, with the position of their node."""
    starts, stops = incidence.indptr[nodes], incidence.indptr[nodes + 1]
    counts = stops - starts
    owner = np.repeat(np.arange(nodes.size), counts)
    idx = incidence.indices[np.repeat(starts - np.cumsum(np.r_[0, counts[:-1]]), counts) + np.arange(counts.sum())]
    return idx, owner


def assemble_column(ctx: ColumnContext, j: int) -> LocalColumn:
    T = ctx.T
    v = ctx.state_node[j]
    row = slice(ctx.node_hops.indptr[v], ctx.node_hops.indptr[v + 1])
    nodes = ctx.node_hops.indices[row]
    node_hop = ctx.node_hops.data[row].astype(float) - 1.0
    sup_states, owner = _gather(ctx.node_states, nodes)
    sup_hop = node_hop[owner]
    act, a_owner = _gather(ctx.node_actuators, nodes)
    act_hop = node_hop[a_owner]
    order = np.argsort(act)
    act, act_hop = act[order], act_hop[order]

    # every row any support column can touch through A or B belongs to the local problem
    touched = [sup_states, _csc_rows(ctx.A_csc, sup_states), _csc_rows(ctx.B_csc, act)]
    local = unique(np.concatenate(touched))
    hop_local = np.full(local.size, np.inf)
    hop_local[np.searchsorted(local, sup_states)] = sup_hop

    A_loc = _dense_block(ctx.A_csr, local, local)
    B_loc = _dense_block(ctx.B_csr, local, act)
    Q_loc = _dense_block(ctx.Q, local, local)
    Ru_loc = _dense_block(ctx.Ru, act, act)

    maskR = hop_local[None, :] <= ctx.radius_R[:, None]     # (T+1, nl); row 0 unused (R(0) = 0)
    maskM = act_hop[None, :] <= ctx.radius_M[:, None]        # (T+1, na)
    maskR[0] = False
    if ctx.problem is not None:  # sensing delay s: M(k) waits for delta-hat to arrive (conventions section 3)
        maskM &= ctx.problem.sensing_allows(np.arange(T + 1)[:, None], act_hop[None, :])

    # variable layout: r_1..r_T then m_0..m_T, each on its support (row-major over (k, entry))
    r_k, r_loc = np.nonzero(maskR)
    m_k, m_loc = np.nonzero(maskM)
    n_r, n_m = r_k.size, m_k.size
    n_var = n_r + n_m
    r_var = np.arange(n_r)
    m_var = n_r + np.arange(n_m)

    # equation e < T: r_{e+1} - A r_e - B m_e = e_j [e = 0];  FIR equation e = T: A r_T + B m_T = 0.
    # Every cell of C is written at most once, so one fancy assignment per term suffices.
    n_eq = T + (1 if ctx.fir else 0)
    nl = local.size
    C = np.zeros((n_eq * nl, n_var))
    b = np.zeros(n_eq * nl)
    C[(r_k - 1) * nl + r_loc, r_var] = 1.0
    last = T if ctx.fir else T - 1
    ra = r_k <= last                       # r_k enters equation k through A (k >= 1 always)
    ma = m_k <= last
    lane = np.arange(nl)[:, None]
    if np.any(ra):
        sign = np.where(r_k[ra] < T, -1.0, 1.0)
        C[r_k[ra][None, :] * nl + lane, r_var[ra][None, :]] = sign * A_loc[:, r_loc[ra]]
    if np.any(ma):
        sign = np.where(m_k[ma] < T, -1.0, 1.0)
        C[m_k[ma][None, :] * nl + lane, m_var[ma][None, :]] = sign * B_loc[:, m_loc[ma]]
    b[int(np.searchsorted(local, j))] = 1.0
    keep = np.any(C != 0.0, axis=1) | (b != 0.0)
    C, b = C[keep], b[keep]
    eq_k, eq_row = np.repeat(np.arange(n_eq), nl)[keep], np.tile(local, n_eq)[keep]

    # H = 2 blockdiag over (kind, k) of the weights restricted to each support
    H = np.zeros((n_var, n_var))
    same = r_k[:, None] == r_k[None, :]
    H[:n_r, :n_r] = np.where(same, 2.0 * Q_loc[np.ix_(r_loc, r_loc)], 0.0)
    same = m_k[:, None] == m_k[None, :]
    H[n_r:, n_r:] = np.where(same, 2.0 * Ru_loc[np.ix_(m_loc, m_loc)], 0.0)

    var_kind = np.concatenate([np.zeros(n_r, np.int8), np.ones(n_m, np.int8)])
    var_k = np.concatenate([r_k, m_k])
    var_row = np.concatenate([local[r_loc], act[m_loc]])
    return LocalColumn(column=j, H=H, C=C, b=b, var_kind=var_kind, var_k=var_k, var_row=var_row, eq_k=eq_k,
                       eq_row=eq_row)


def _csc_rows(mat_csc: sp.csc_array, cols: np.ndarray) -> np.ndarray:
    """Row indices of the stored entries in columns `cols` (with repeats; callers take unique)."""
    starts, stops = mat_csc.indptr[cols], mat_csc.indptr[cols + 1]
    counts = stops - starts
    total = int(counts.sum())
    flat = np.repeat(starts - np.cumsum(np.r_[0, counts[:-1]]), counts) + np.arange(total)
    return mat_csc.indices[flat]


def _dense_block(mat: sp.csr_array, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """mat[rows][:, cols] as a dense array, read straight from the CSR arrays (`cols` unique)."""
    out = np.zeros((rows.size, cols.size))
    if rows.size == 0 or cols.size == 0:
        return out
    starts, stops = mat.indptr[rows], mat.indptr[rows + 1]
    counts = stops - starts
    total = int(counts.sum())
    if total == 0:
        return out
    flat = np.repeat(starts - np.cumsum(np.r_[0, counts[:-1]]), counts) + np.arange(total)
    hit_col = mat.indices[flat]
    sorter = np.argsort(cols, kind="stable")
    pos = np.minimum(np.searchsorted(cols, hit_col, sorter=sorter), cols.size - 1)
    inside = cols[sorter[pos]] == hit_col
    hit_row = np.repeat(np.arange(rows.size), counts)
    np.add.at(out, (hit_row[inside], sorter[pos[inside]]), mat.data[flat][inside])
    return out


def constraint_scale(C: np.ndarray, b: np.ndarray, z: np.ndarray) -> float:
    """|C|_inf |z|_inf + |b|_inf: the size of the terms whose round-off a computed Cz - b carries."""
    row = float(np.abs(C).sum(axis=1).max(initial=0.0)) if C.size else 0.0
    return row * float(np.abs(z).max(initial=0.0)) + float(np.abs(b).max(initial=0.0))


def feasibility_tolerance(C: np.ndarray, b: np.ndarray, z: np.ndarray) -> float:
    """The largest constraint residual |Cz - b|_inf still read as round-off: FEASIBILITY_FACTOR
    machine epsilons of the problem's scale (`constraint_scale`). One rule for every solver path
    (fast, rank-revealing, batched, cvxpy polish) and for the infeasibility diagnosis."""
    return FEASIBILITY_FACTOR * _EPS * constraint_scale(C, b, z)


def solve_column_kkt(col: LocalColumn) -> np.ndarray:
    """The column's exact optimum of min z'Hz/2 subject to Cz = b.

    Fast path: LAPACK sysv on the KKT system [H C'; C 0], refined once with its factorization and
    accepted only when the refinement's correction shows the solution accurate and the constraints
    hold to `feasibility_tolerance`. Redundant constraints (a rank-deficient C: common with FIR
    conditions, multi-state nodes and sensing delays) make the KKT matrix singular; then, or when
    the check fails, the rank-revealing path decides: a pivoted QR of C' gives the rank, a
    particular solution and a null-space basis Z, and the reduced system Z'HZ gives the optimum.
    A miss on constraints too ill-conditioned for that QR (condition above 1/sqrt(eps)) goes to the SVD
    (`_decide_by_svd`): a design is returned only when it meets `feasibility_tolerance`.
    Raises ColumnInfeasible when Cz = b is inconsistent beyond round-off (provably so, for the ill-conditioned
    ones), ColumnNumericalFailure when the numbers leave float64 (overflow) or float64 cannot decide, never
    a numpy warning."""
    conditioning = 1.0
    with np.errstate(all="ignore"):
        z = _solve_kkt_fast(col)
        if z is None:
            z, conditioning = _solve_null_space(col)
        if not np.all(np.isfinite(z)):
            raise ColumnNumericalFailure(col.column, "the solution overflows float64")
        residual = _violation(col, z)
        tolerance = feasibility_tolerance(col.C, col.b, z)
        if not (np.isfinite(residual) and np.isfinite(tolerance)):
            raise ColumnNumericalFailure(col.column, "the constraint residual overflows float64")
    if residual > tolerance:
        growth = _growth(col)
        if not growth * _EPS <= 1.0:
            raise ColumnNumericalFailure(col.column, f"the response may grow by {growth:.1e} over the horizon "
                                                     f"(|A|^T), beyond float64's precision, so a constraint miss "
                                                     f"of {residual:.2g} cannot tell round-off from infeasibility")
        if not conditioning <= _DECIDABLE:
            # the independent constraints are near-singular in float64: the pivoted QR cannot tell, so the
            # singular values decide (a rescue solve, a certain inconsistency, or no verdict at all)
            return _decide_by_svd(col, conditioning)
        raise ColumnInfeasible(col.column, residual, tolerance)
    return z


def _decide_by_svd(col: LocalColumn, conditioning: float) -> np.ndarray:
    """The verdict on a column whose kept constraints are too ill-conditioned for the pivoted QR: the
    SVD of the row-equilibrated C gives the numerical rank r (singular values above max(n, p) eps
    sigma_1), the least-squares solution on those r directions plus the H-optimal null-space part,
    refined. Then
    - it meets the constraints to `feasibility_tolerance`: that z is returned (a design whose maps meet
      the constraints, found through the rank-revealing path);
    - else, when C has full numerical column rank, the miss lies in C's left null space, which has that
      dimension whatever the data's last bits: it is certain beyond the first-order bound on how much
      float64 perturbations of C and b move a least-squares residual, eps (|C| |z| + |C| |r| / sigma_r + |b|),
      and the column is infeasible;
    - else no float64 solve can decide (a singular value at round-off level may be exactly zero or not):
      ColumnNumericalFailure, saying how far the best float64 design misses."""
    import scipy.linalg as sla

    H, C, b = col.H, col.C, col.b
    n, p = H.shape[0], C.shape[0]
    undecided = ColumnNumericalFailure(col.column, f"its constraints are too ill-conditioned in float64 "
                                                   f"(condition ~{conditioning:.1e}) to decide feasibility")
    if max(n, p) > SVD_DECISION_LIMIT:
        raise undecided
    with np.errstate(all="ignore"):
        norms = np.sqrt(np.einsum("ij,ij->i", C, C))
        weight = np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 1.0)
        U = None
        for driver in ("gesdd", "gesvd"):   # the divide-and-conquer driver, the QR-iteration one if it fails
            try:
                U, s, Vt = sla.svd(C * weight[:, None], full_matrices=True, check_finite=False,
                                   lapack_driver=driver)
                break
            except (np.linalg.LinAlgError, ValueError):
                continue
        if U is None:
            raise undecided
        rank = int(np.count_nonzero(s > max(n, p) * _EPS * s[0])) if s.size and s[0] > 0 else 0
        Ur, sr, Y, Z = U[:, :rank], s[:rank], Vt[:rank].T, Vt[rank:].T

        def range_part(target: np.ndarray) -> np.ndarray:   # least-squares on the kept directions
            return Y @ ((Ur.T @ (weight * target)) / sr)

        reduced = psd_solver(Z.T @ H @ Z) if Z.shape[1] else None
        z = range_part(b)
        for _ in range(4):   # refinement: constraints, then stationarity on the null space
            if Z.shape[1]:
                z = z - Z @ reduced(Z.T @ (H @ z))
            z = z + range_part(b - C @ z)
        if Z.shape[1]:
            z = z - Z @ reduced(Z.T @ (H @ z))
            z = z + range_part(b - C @ z)
        residual = _violation(col, z)
        tolerance = feasibility_tolerance(C, b, z)
    if not (np.all(np.isfinite(z)) and np.isfinite(residual)):
        raise ColumnNumericalFailure(col.column, "the rank-revealing solve overflows float64")
    if residual <= tolerance:
        return z
    miss = (weight * (C @ z - b))
    if rank == n and rank:
        scale = float(np.abs(s[0]))
        bound = FEASIBILITY_FACTOR * _EPS * (scale * float(np.linalg.norm(z)) + scale * float(np.linalg.norm(miss))
                                             / float(sr[-1]) + float(np.linalg.norm(weight * b)))
        if float(np.linalg.norm(miss)) > bound:
            raise ColumnInfeasible(col.column, residual, tolerance)
    need = float(np.linalg.norm(miss)) / (max(n, p) * _EPS * float(s[0])) if s.size and s[0] > 0 else float("inf")
    raise ColumnNumericalFailure(
        col.column, f"its constraints are too ill-conditioned in float64 (condition ~{conditioning:.1e}; "
                    f"{min(n, p) - rank} singular value(s) at round-off level) to decide feasibility: the best "
                    f"float64 design misses them by {residual:.2g}, beyond the {tolerance:.2g} that round-off "
                    f"allows; an exact one, if any, lives on directions float64 cannot resolve (gains of at least "
                    f"{need:.1e}, against {float(np.abs(z).max()):.3g} here)")


def _solve_kkt_fast(col: LocalColumn) -> np.ndarray | None:
    """sysv on the KKT system plus one step of iterative refinement; None unless verified."""
    n, p = col.H.shape[0], col.C.shape[0]
    K = np.zeros((n + p, n + p))
    K[:n, :n] = col.H
    K[:n, n:] = col.C.T
    K[n:, :n] = col.C
    rhs = np.zeros(n + p)
    rhs[n:] = col.b
    # LAPACK's symmetric-indefinite driver straight away: scipy.linalg.solve adds a condition
    # estimate and warning machinery that cost more than the factorization at these sizes
    # a workspace for the blocked factorization (the wrapper's default, n, forces the unblocked one)
    sysv, sytrs = ldl_solvers()
    factor, ipiv, sol, info = sysv(K, rhs, lwork=32 * (n + p))
    if info != 0 or not np.all(np.isfinite(sol)):
        return None
    correction, info = sytrs(factor, ipiv, rhs - K @ sol)
    if info != 0 or not np.all(np.isfinite(correction)):
        return None
    z = sol[:n] + correction[:n]
    # the first refinement step measures the error of the factorized solve: on a singular or badly
    # conditioned KKT matrix it is as large as the solution, on a well-posed one round-off
    if np.abs(correction[:n]).max(initial=0.0) > _FAST_PATH_ACCURACY * max(np.abs(z).max(initial=0.0), _TINY):
        return None
    if _violation(col, z) > feasibility_tolerance(col.C, col.b, z):
        return None
    return z


def _solve_null_space(col: LocalColumn) -> tuple[np.ndarray, float]:
    """Rank-revealing solve: with D equilibrating C's rows, (DC)'P = QR (pivoted), rank r from R's
    diagonal; z = Y u + Z w with R11' u = (Db)[P[:r]] and (Z'HZ) w = -Z'HYu, then one refinement
    step of both parts. Returns z and the condition estimate |R_00| / |R_rr| of the kept constraints."""
    import scipy.linalg as sla

    H, C, b = col.H, col.C, col.b
    n, p = H.shape[0], C.shape[0]
    if p == 0 or n == 0:
        return np.zeros(n), 1.0
    # rows equilibrated first (same solution set): an identity row beside rows of a large A would
    # otherwise read as round-off to the rank test
    norms = np.sqrt(np.einsum("ij,ij->i", C, C))
    weight = np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 1.0)
    Qf, Rf, piv = sla.qr((C * weight[:, None]).T, mode="full", pivoting=True, check_finite=False)
    diag = np.abs(np.diag(Rf))
    rank = int(np.count_nonzero(diag > max(n, p) * _EPS * diag[0])) if diag.size and diag[0] > 0 else 0
    R11, rows = Rf[:rank, :rank], piv[:rank]
    Y, Z = Qf[:, :rank], Qf[:, rank:]

    def range_part(target: np.ndarray) -> np.ndarray:  # Y u with R11' u = (D target)[rows]
        if rank == 0:
            return np.zeros(n)
        return Y @ sla.solve_triangular(R11, (weight * target)[rows], trans="T", check_finite=False)

    z = range_part(b)
    if Z.shape[1]:
        HZ = H @ Z
        reduced = psd_solver(Z.T @ HZ)
        z = z - Z @ reduced(HZ.T @ z)
    # one refinement step: restore the constraints, then stationarity on the null space
    z = z + range_part(b - C @ z)
    if Z.shape[1]:
        z = z - Z @ reduced(HZ.T @ z)
    return z, (float(diag[0] / diag[rank - 1]) if rank else 1.0)


def _growth(col: LocalColumn) -> float:
    """An upper bound on how much the local dynamics can amplify over the horizon: (|[A B]|_inf)^T,
    read from C's rows (each holds -A and -B beside the identity of the next step)."""
    if col.C.size == 0:
        return 1.0
    step = max(float(np.abs(col.C).sum(axis=1).max()) - 1.0, 1.0)
    horizon = int(col.var_k.max(initial=1))
    with np.errstate(over="ignore"):
        return float(np.float64(step) ** horizon)


def _violation(col: LocalColumn, z: np.ndarray) -> float:
    return float(np.abs(col.C @ z - col.b).max(initial=0.0))
