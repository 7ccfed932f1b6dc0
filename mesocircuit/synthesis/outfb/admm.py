"""The output-feedback QP (conventions section 9) at scale: consensus ADMM between a column copy and a row
copy of the four maps (Wang, Matni & Doyle, "Separable and localized system level synthesis", TAC 2018),
each step a set of small local problems factored once, batched over classes of identical local problems.

The column step owns the equations that separate by columns (R(k+1) = A R(k) + B M(k) per column of
[R; M], N(k+1) = A N(k) + B L(k) per column of [N; L], R(1) = I) and the H2 objective (it separates by
columns for any Q, R_u); the row step owns the equations that separate by rows (R(k+1) = R(k) A + N(k) C
per row of [R N], M(k+1) = M(k) A + L(k) C per row of [M L], R(1) = I). In variables scaled to unit
cost weight the iteration is Douglas-Rachford (= ADMM with the scaled dual):

    x = argmin_{column constraints} z'Hz + rho/2 |z - s|^2      (per column, one affine map of s)
    y = projection of 2x - s onto the row constraints           (per row, one affine map)
    s <- s + y - x

accelerated by Anderson mixing (the map is affine, so this is a Krylov-like acceleration of the same
fixed point). Local problems whose data (sizes, scaled coefficients, weights, right-hand sides in
the local order) are bit-for-bit equal share one factorization: on a homogeneous ring a few
classes serve every column and row; a jittered plant gets one class per unit and is batched instead.
Everything is linear in the number of local problems.

Stopping, and why jittered plants used to stall. The cost weights span eight decades (sigma_w^2 Q = 1
on R, sigma_v^2 Q = 1e-2 on N, R_u = 1e-6 on M, sigma_v^2 R_u = 1e-8 on L on the paper's ring) against
one rho = 2. In the directions where only those tiny weights pin the optimum (the late-horizon entries
of L, M, N, which the truncated problem's equations barely constrain) Douglas-Rachford contracts by
1 - O(w / rho) per iteration: a power iteration on the jittered ring(100) finds its slowest mode there,
at 0.999 per iteration, growing with k like the plant's modes. A homogeneous ring has a handful of
such modes (its iterates keep the ring's symmetry), which Anderson(20) removes in about 100
iterations; a jittered one has one per local problem, a cluster Anderson's 20 vectors cannot resolve,
so the residual crawls from 1e-7 to 1e-10 over thousands of iterations (2392 at n = 1000) and a stall
window of 400 could end the run unconverged. Those modes hardly move the cost: at a residual of 4e-7
the cost already equals the exact path's to 3e-10 relative. Scaling the metric by the weights
(rho per entry ~ its weight) or by the plant's growth in k, a smaller or larger rho, and
over-relaxation were each measured and each made the tail worse. So the iteration stops at
ADMM_TOL = 1e-8 relative (STOPPING_RULE), the accuracy the issue's 1e-6 target needs with margin:
measured on jittered rings, the cost then equals the exact path's to <= 1e-12 relative, the maps to
~1e-6 of their scale and the row equations hold to the same 1e-8 (the column copy satisfies its own
exactly). Both steps' maps are symmetric (x = scale U'U s + g), so one factor U is stored per local
problem, and the setup factors them in chunks of bounded memory: half the memory it took before, which
is what lets the jittered ring(10^4), one factorization per local problem, fit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = ["ADMMReport", "solve_admm", "STOPPING_RULE", "ADMM_TOL"]

# the default tolerance of both residuals (relative, see STOPPING_RULE): enough for the cost to equal the
# exact path's to 1e-6 relative with a margin of 1e4 and more (module docstring)
ADMM_TOL = 1e-8
STOPPING_RULE = ("stop when the primal residual max|x - y| (the column and the row copy of the maps' "
                 "entries) and the dual residual rho max|y - y_prev| are both <= tol times max(1, max|y|) "
                 f"(tol {ADMM_TOL:g} unless asked otherwise)")

# classes with more members than this are applied by one matrix product each; smaller ones are batched
_LOOP_CLASS_MEMBERS = 8
# relative singular-value cut of the local constraint matrices (redundant equations)
_RANK_RTOL = 1e-11
# a local constraint matrix whose unpivoted QR triangle has |r_ii| within this ratio of the largest is taken
# to have full row rank (QR null space); below it the SVD decides the rank
_QR_RANK_RTOL = 1e-6
# stop when the primal residual has not halved in this many iterations
_STALL = 400
_METRIC = 0.0
# the dense local matrices (and SVD factors) of one setup chunk: at most about this many bytes
_CHUNK_BYTES = 256 * 2**20
# Anderson keeps 2 * memory vectors of the unknowns' size: at most this many bytes
_ANDERSON_BYTES = 11 * 10**8


@dataclass(frozen=True)
class ADMMReport:
    """How the ADMM converged: iterations, final primal / dual residuals (relative, see STOPPING_RULE),
    rho, the number of local problems and of classes per step, setup / iteration times, and the primal
    residual history (one entry per iteration)."""

    iterations: int
    primal_residual: float
    dual_residual: float
    converged: bool
    rho: float
    tol: float
    units: dict
    classes: dict
    setup_time: float
    iterate_time: float
    anderson_memory: int
    history: tuple = field(default=(), repr=False)
    stopping_rule: str = STOPPING_RULE

    def summary(self, timings: bool = False) -> str:
        """What the ADMM did and reached, the same for the same problem (it goes into the report JSON's
        notes); `timings` adds the wall times of its setup and iterations (for a message)."""
        units = ", ".join(f"{k} {self.units[k]} local problems in {self.classes[k]} classes" for k in self.units)
        state = "converged" if self.converged else "NOT converged"
        return (f"ADMM {state} in {self.iterations} iterations (rho = {self.rho:g}, Anderson memory "
                f"{self.anderson_memory}): primal residual {self.primal_residual:.2g}, dual residual "
                f"{self.dual_residual:.2g} (tol {self.tol:g}); {units}"
                + (f"; setup {self.setup_time:.2f} s, iterations {self.iterate_time:.2f} s" if timings else ""))


# ------------------------------------------------------------------ local problems and their classes

@dataclass
class _Bucket:
    """Local problems with the same number of variables (and a chunk of their classes): `idx[u]` their
    global variables (local order), `cls[u]` their class within the bucket (members sorted by class),
    and the classes' affine maps x = scale U^T (U s) + g in factored form (U: k x nv onto the local
    feasible directions in the step's metric, k = the local degrees of freedom, usually far fewer than
    nv; the map is symmetric, so one factor is stored)."""

    idx: np.ndarray
    cls: np.ndarray
    U: np.ndarray
    scale: float
    g: np.ndarray
    starts: np.ndarray   # member range of each class in idx (sorted by class)

    def apply(self, v: np.ndarray, out: np.ndarray) -> None:
        V = v[self.idx]
        n_cls = self.U.shape[0]
        if n_cls == self.idx.shape[0]:          # one member per class (jittered): batched products
            Z = np.matmul(np.swapaxes(self.U, 1, 2), np.matmul(self.U, V[:, :, None]))[:, :, 0]
        else:
            Z = np.empty_like(V)
            for c in range(n_cls):
                a, b = self.starts[c], self.starts[c + 1]
                np.matmul(V[a:b] @ self.U[c].T, self.U[c], out=Z[a:b])
        if self.scale != 1.0:
            Z *= self.scale
        if n_cls == self.idx.shape[0]:
            Z += self.g
        else:
            for c in range(n_cls):
                Z[self.starts[c]:self.starts[c + 1]] += self.g[c]
        out[self.idx] = Z


@dataclass
class _Step:
    buckets: list
    n_units: int
    n_classes: int

    def apply(self, v: np.ndarray) -> np.ndarray:
        out = np.empty_like(v)
        for bucket in self.buckets:
            bucket.apply(v, out)
        return out


class NoSharing(Exception):
    """Asked for shared local problems only, and most local problems differ (a jittered plant)."""


class LocalInfeasible(Exception):
    """A local problem's own equations are inconsistent."""

    def __init__(self, residual: float):
        super().__init__(f"local equations inconsistent (residual {residual:.3g})")
        self.residual = residual


def _mix(x: np.ndarray) -> np.ndarray:
    """A 64-bit integer hash (splitmix64 finalizer), elementwise, wrapping."""
    x = x.astype(np.uint64, copy=True)
    with np.errstate(over="ignore"):
        x ^= x >> np.uint64(30)
        x *= np.uint64(0xBF58476D1CE4E5B9)
        x ^= x >> np.uint64(27)
        x *= np.uint64(0x94D049BB133111EB)
        x ^= x >> np.uint64(31)
    return x


def _build_step(unit_of_var: np.ndarray, E: sp.csr_array, e: np.ndarray, Hs: sp.coo_array | None,
                rho: float, shared_only: bool = False) -> _Step:
    """The local problems of one step. `unit_of_var` (compact ids), `E` the step's equations (scaled,
    every row inside one unit), `Hs` the scaled weights (column step only: every entry inside one unit)."""
    n_vars = unit_of_var.size
    n_units = int(unit_of_var.max()) + 1
    order = np.argsort(unit_of_var, kind="stable")                 # variables by unit, then global index
    nv = np.bincount(unit_of_var, minlength=n_units)
    vstart = np.r_[0, np.cumsum(nv)]
    pos = np.empty(n_vars, dtype=np.int64)
    pos[order] = np.arange(n_vars) - vstart[unit_of_var[order]]
    # equations: unit of the first variable in each row (all of a row's variables share it)
    Ec = sp.coo_array(E)
    eq_unit = np.full(E.shape[0], -1, dtype=np.int64)
    eq_unit[Ec.row] = unit_of_var[Ec.col]
    if np.any(unit_of_var[Ec.col] != eq_unit[Ec.row]) or np.any(eq_unit < 0):
        raise AssertionError("an equation couples two local problems of one ADMM step")
    eorder = np.argsort(eq_unit, kind="stable")
    ne = np.bincount(eq_unit, minlength=n_units)
    estart = np.r_[0, np.cumsum(ne)]
    epos = np.empty(E.shape[0], dtype=np.int64)
    epos[eorder] = np.arange(E.shape[0]) - estart[eq_unit[eorder]]

    # signature entries (unit, tag, a, b, value): sizes, E, e, H in the local order
    units, tags, aa, bb, vals = [np.arange(n_units)], [np.zeros(n_units, np.int64)], [nv], [ne], \
        [np.zeros(n_units)]
    units.append(eq_unit[Ec.row]), tags.append(np.ones(Ec.nnz, np.int64)), aa.append(epos[Ec.row])
    bb.append(pos[Ec.col]), vals.append(Ec.data)
    units.append(eq_unit), tags.append(np.full(e.size, 2, np.int64)), aa.append(epos)
    bb.append(np.zeros(e.size, np.int64)), vals.append(e)
    if Hs is not None and Hs.nnz:
        hu = unit_of_var[Hs.row]
        if np.any(hu != unit_of_var[Hs.col]):
            raise AssertionError("a weight couples two local problems of the ADMM column step")
        units.append(hu), tags.append(np.full(Hs.nnz, 3, np.int64)), aa.append(pos[Hs.row])
        bb.append(pos[Hs.col]), vals.append(Hs.data)
    unit = np.concatenate(units)
    tag, a, b = np.concatenate(tags), np.concatenate(aa), np.concatenate(bb)
    val = np.ascontiguousarray(np.concatenate(vals) + 0.0)
    del units, tags, aa, bb, vals
    srt = np.lexsort((b, a, tag, unit))
    unit, tag, a, b, val = unit[srt], tag[srt], a[srt], b[srt], val[srt]
    del srt
    bits = val.view(np.uint64)
    position = (tag.astype(np.uint64) << np.uint64(58)) ^ (a.astype(np.uint64) << np.uint64(29)) ^ b.astype(np.uint64)
    code = _mix(bits ^ _mix(position))
    del position
    cnt = np.bincount(unit, minlength=n_units)
    cstart = np.r_[0, np.cumsum(cnt)]
    h1 = np.add.reduceat(code, cstart[:-1])
    h2 = np.add.reduceat(_mix(code ^ np.uint64(0x9E3779B97F4A7C15)), cstart[:-1])
    del code
    korder = np.lexsort((np.arange(n_units), h2, h1))
    new = np.r_[True, (h1[korder[1:]] != h1[korder[:-1]]) | (h2[korder[1:]] != h2[korder[:-1]])]
    group = np.empty(n_units, dtype=np.int64)
    group[korder] = np.cumsum(new) - 1
    rep = korder[new][group]                                     # smallest unit of each hash group
    # exact check: every member's entries equal its representative's, value by value
    members = np.flatnonzero(rep != np.arange(n_units))
    same = cnt[members] == cnt[rep[members]]
    if members.size:
        length = np.where(same, cnt[members], 0)
        flat_m = np.repeat(cstart[members], length) + (np.arange(length.sum()) -
                                                       np.repeat(np.r_[0, np.cumsum(length)[:-1]], length))
        flat_r = flat_m - np.repeat(cstart[members], length) + np.repeat(cstart[rep[members]], length)
        diff = (tag[flat_m] != tag[flat_r]) | (a[flat_m] != a[flat_r]) | (b[flat_m] != b[flat_r]) | \
            (bits[flat_m] != bits[flat_r])
        bad = np.zeros(members.size, dtype=bool)
        np.logical_or.at(bad, np.repeat(np.arange(members.size), length), diff)
        same &= ~bad
        rep[members[~same]] = members[~same]
    reps = np.unique(rep)
    if shared_only and reps.size > n_units // 2:
        raise NoSharing(f"{reps.size} distinct local problems among {n_units}")
    class_of = np.searchsorted(reps, rep)

    # dense local data of each class representative, solved in chunks of equal sizes (the dense batch of
    # local matrices and their SVDs is the setup's peak memory: a chunk bounds it)
    buckets = []
    for size in np.unique(nv):
        in_bucket = np.flatnonzero(nv == size)
        cls_units = np.unique(class_of[in_bucket])               # classes in this bucket
        rep_units = reps[cls_units]
        local_of = np.searchsorted(cls_units, class_of[in_bucket])   # class (index into cls_units) per member
        chunk = max(1, _CHUNK_BYTES // (8 * int(size) * int(size) * 3))
        for n_eq in np.unique(ne[rep_units]):
            pick_all = np.flatnonzero(ne[rep_units] == n_eq)
            for c0 in range(0, pick_all.size, chunk):
                pick = pick_all[c0:c0 + chunk]
                scale, U, g = _local_maps(rep_units[pick], int(size), int(n_eq), unit, tag, a, b, val, cstart,
                                          rho if Hs is not None else None)
                slot = np.full(cls_units.size, -1, dtype=np.int64)
                slot[pick] = np.arange(pick.size)
                mine = np.flatnonzero(slot[local_of] >= 0)
                local_cls = slot[local_of[mine]]
                mo = np.argsort(local_cls, kind="stable")   # members sorted by class, each class contiguous
                members_sorted = in_bucket[mine[mo]]
                local_cls = local_cls[mo]
                idx = order[vstart[members_sorted][:, None] + np.arange(size)[None, :]]
                starts = np.searchsorted(local_cls, np.arange(pick.size + 1))
                buckets.append(_Bucket(idx=idx, cls=local_cls, U=np.ascontiguousarray(U), scale=scale, g=g,
                                       starts=starts))
    return _Step(buckets=buckets, n_units=n_units, n_classes=int(reps.size))


def _local_maps(rep_units, nv, ne, unit, tag, a, b, val, cstart, rho):
    """Affine maps x = scale U'U s + g of a batch of local problems (same sizes): with rho, argmin x'Hx +
    rho/2 |x - s|^2 s.t. E x = e (scale rho, U = N L^-1 with W = 2H + rho I = L L'); without, the
    projection of s onto E x = e (scale 1, U = N). N: the null space's basis of E L^-T from its full SVD
    (rank-revealing: redundant equations are harmless, inconsistent ones raise LocalInfeasible); U is
    k x nv. Returns (scale, U, g)."""
    nb = rep_units.size
    E = np.zeros((nb, ne, nv))
    e = np.zeros((nb, ne))
    H = np.zeros((nb, nv, nv))
    lengths = cnt = cstart[rep_units + 1] - cstart[rep_units]
    flat = np.repeat(cstart[rep_units], lengths) + \
        (np.arange(cnt.sum()) - np.repeat(np.r_[0, np.cumsum(cnt)[:-1]], cnt))
    which = np.repeat(np.arange(nb), lengths)
    t, ra, rb, rv = tag[flat], a[flat], b[flat], val[flat]
    m = t == 1
    E[which[m], ra[m], rb[m]] = rv[m]
    m = t == 2
    e[which[m], ra[m]] = rv[m]
    m = t == 3
    H[which[m], ra[m], rb[m]] = rv[m]
    eye = np.eye(nv)
    Linv = linv = None
    if rho is not None:
        W = 2.0 * H + rho * eye
        if np.count_nonzero(H) == np.count_nonzero(np.diagonal(H, axis1=1, axis2=2)):
            linv = 1.0 / np.sqrt(np.diagonal(W, axis1=1, axis2=2))   # diagonal Q, R_u: L^-1 = diag(linv)
            Mx = E * linv[:, None, :]                                 # E L^-T
        else:
            Lw = np.linalg.cholesky(W)
            Linv = np.linalg.inv(Lw)                                  # W^-1 = Linv' Linv
            Mx = E @ np.swapaxes(Linv, 1, 2)                          # E L^-T
    else:
        Mx = E
    if ne:
        N, eta0 = _null_space(Mx, e)
    else:
        N = np.broadcast_to(np.eye(nv), (nb, nv, nv)).copy()
        eta0 = np.zeros((nb, nv))
    if rho is None:                                                   # projection: x = N'N s + eta0
        return 1.0, N, eta0
    if linv is not None:
        return float(rho), N * linv[:, None, :], linv * eta0
    LinvT = np.swapaxes(Linv, 1, 2)
    g = np.einsum("bij,bj->bi", LinvT, eta0)
    return float(rho), N @ Linv, g                                   # G = rho L^-T N'N L^-1 = rho U'U


def _null_space(Mx: np.ndarray, e: np.ndarray):
    """A batch's null-space bases N (k x nv, orthonormal rows, zero rows where a member's null space is smaller
    than the batch's widest) and Mx^+ e; raises LocalInfeasible when some Mx x = e has no solution.

    Members of full row rank (the common case) take a complete QR of Mx' (its last nv - ne columns span the
    null space; Mx^+ e = Q1 R1'^-1 e), at about half an SVD's cost; the others (redundant equations, or a
    triangle R1 whose diagonal spans more than _QR_RANK_RTOL, where QR without pivoting reveals no rank)
    take the rank-revealing full SVD with the relative cut _RANK_RTOL."""
    nb, ne, nv = Mx.shape
    rank = np.full(nb, min(ne, nv), dtype=np.int64)
    eta0 = np.zeros((nb, nv))
    bases = {}
    svd_members = np.arange(nb)
    if ne < nv:
        Q, Rq = np.linalg.qr(np.swapaxes(Mx, 1, 2), mode="complete")    # Mx' = Q R, Q nv x nv
        diag = np.abs(np.diagonal(Rq[:, :ne, :], axis1=1, axis2=2))
        full = diag.min(axis=1) > _QR_RANK_RTOL * np.maximum(diag.max(axis=1), 1e-300)
        qr_members = np.flatnonzero(full)
        svd_members = np.flatnonzero(~full)
        if qr_members.size:
            R1 = Rq[qr_members, :ne, :]
            u = np.linalg.solve(np.swapaxes(R1, 1, 2), e[qr_members][:, :, None])[:, :, 0]   # R1' u = e
            eta0[qr_members] = np.einsum("bij,bj->bi", Q[qr_members, :, :ne], u)
            bases["qr"] = (qr_members, np.swapaxes(Q[qr_members, :, ne:], 1, 2))
        del Q, Rq
    if svd_members.size:
        M_s, e_s = Mx[svd_members], e[svd_members]
        U, sv, Vt = np.linalg.svd(M_s, full_matrices=True)          # Vt: nv x nv, its last rows span null(Mx)
        r = min(ne, nv)
        keep = sv > _RANK_RTOL * np.maximum(sv[:, :1], 1e-300)
        rank[svd_members] = keep.sum(axis=1)
        inv_s = np.where(keep, 1.0 / np.where(keep, sv, 1.0), 0.0)
        Ue = np.einsum("bij,bi->bj", U[:, :, :r], e_s) * inv_s          # Sigma^+ U' e
        eta0[svd_members] = np.einsum("bkj,bk->bj", Vt[:, :r] * keep[:, :, None], Ue)   # Mx^+ e
        bases["svd"] = (svd_members, Vt)
    resid = e - np.einsum("bij,bj->bi", Mx, eta0)
    scale = np.maximum(1.0, np.abs(e).max(axis=1))
    worst = float((np.abs(resid).max(axis=1) / scale).max(initial=0.0))
    if worst > 1e-8:
        raise LocalInfeasible(worst)
    k = int(nv - rank.min())
    N = np.zeros((nb, k, nv))
    if "qr" in bases:                                                # nv - ne null rows, last in N
        members, null = bases["qr"]
        N[members, k - (nv - ne):] = null
    if "svd" in bases:
        members, Vt = bases["svd"]
        N[members] = Vt[:, nv - k:] * ((nv - k + np.arange(k))[None, :] >= rank[members][:, None])[:, :, None]
    return N, eta0


# ------------------------------------------------------------------ the iteration

def _split(qp, D):
    """Unit ids of every variable in the column and the row step, and each step's equations."""
    fam = qp.var_family.astype(np.int64)
    # column step: [R; M] column j (families 0, 2), [N; L] column q (1, 3)
    col_key = np.where((fam == 0) | (fam == 2), 0, 1) * (int(qp.var_col.max(initial=0)) + 1) + qp.var_col
    row_key = np.where((fam == 0) | (fam == 1), 0, 1) * (int(qp.var_row.max(initial=0)) + 1) + qp.var_row
    col_unit = np.unique(col_key, return_inverse=True)[1].ravel()
    row_unit = np.unique(row_key, return_inverse=True)[1].ravel()
    Cs = sp.csr_array(qp.C @ sp.diags_array(D))
    row_max = np.zeros(Cs.shape[0])
    np.maximum.at(row_max, np.repeat(np.arange(Cs.shape[0]), np.diff(Cs.indptr)), np.abs(Cs.data))
    Es = 1.0 / np.where(row_max > 0, row_max, 1.0)
    Cs = sp.csr_array(sp.diags_array(Es) @ Cs)
    bs = Es * qp.b
    col_eq = np.flatnonzero(np.isin(qp.eq_family, (0, 1, 4)))
    row_eq = np.flatnonzero(np.isin(qp.eq_family, (2, 3, 4)))
    return col_unit, row_unit, (Cs[col_eq], bs[col_eq]), (Cs[row_eq], bs[row_eq])


def solve_admm(qp, tol: float = ADMM_TOL, max_iter: int = 5000, rho: float = 2.0, memory: int = 20,
               shared_only: bool = False, monitor=None, progress=None):
    """minimize z'Hz s.t. C z = b (an assembled `QPData`) by consensus ADMM over column-wise and row-wise
    local problems (module docstring), with one BLAS thread (the local matrices are small: a threaded
    BLAS on a shared machine is many times slower on them). Returns (z, ADMMReport). Raises
    LocalInfeasible when a local problem's own equations are inconsistent; a run that does not
    converge returns converged=False. `shared_only`: raise NoSharing before any factorization when most
    local problems differ (on jittered plants each local problem has its own factorization and the
    iteration needs more steps: "auto" prefers the exact path where that fits). `monitor(it, z)`: called
    with every iteration's column copy (benchmarks trace the cost with it). `progress` (a
    mesocircuit.core.progress.Progress): told the iterations done, the primal residual and the iterations left
    at the residual's rate over the last PROGRESS_WINDOW iterations."""
    from mesocircuit.core.threads import one_blas_thread

    with one_blas_thread():
        return _solve_admm(qp, tol, max_iter, rho, memory, shared_only, monitor, progress)


# the iterations left are estimated from the primal residual's geometric rate over this many iterations
PROGRESS_WINDOW = 20


def _iterations_left(history: list, tol: float) -> float | None:
    """At the rate r of the last PROGRESS_WINDOW iterations, log(tol / residual) / log(r) more (None: no rate)."""
    if len(history) <= PROGRESS_WINDOW or history[-1] <= tol:
        return None if history and history[-1] > tol else 0.0
    old, now = history[-1 - PROGRESS_WINDOW], history[-1]
    if not (0 < now < old):
        return None
    rate = (now / old) ** (1.0 / PROGRESS_WINDOW)
    return math.log(tol / now) / math.log(rate)


def _solve_admm(qp, tol, max_iter, rho, memory, shared_only, monitor=None, progress=None):
    t0 = time.perf_counter()
    w = qp.H.diagonal()
    D = np.where(w > 0, np.where(w > 0, w, 1.0) ** (-0.5 * _METRIC), 1.0)
    col_unit, row_unit, (Ec, ec), (Er, er) = _split(qp, D)
    Hs = sp.coo_array(sp.diags_array(D) @ qp.H @ sp.diags_array(D))
    col = _build_step(col_unit, Ec, ec, Hs, rho, shared_only)
    del Hs
    row = _build_step(row_unit, Er, er, None, rho, shared_only)
    del Ec, Er
    setup = time.perf_counter() - t0

    t1 = time.perf_counter()
    n = qp.n_vars
    memory = int(max(0, min(memory, _ANDERSON_BYTES // max(1, 16 * n))))
    s = np.zeros(n)
    Dy_prev = None
    unit_metric = bool(np.all(D == 1.0))           # _METRIC = 0: no scaling to apply every iteration
    # Anderson differences: F_buf[j] = f - f_old, SF_buf[j] = (s - s_old) + (f - f_old) (the update only ever
    # uses their sum), so an iteration reads each buffer once (they are 2 * memory vectors of n: at 10^4
    # nodes the buffers, not the local products, are most of an iteration's memory traffic)
    SF_buf, F_buf = np.empty((max(memory, 1), n)), np.empty((max(memory, 1), n))
    gram = np.zeros((max(memory, 1), max(memory, 1)))
    count = head = 0
    s_old = f_old = None
    history = []
    primal = dual = np.inf
    converged = False
    it = 0
    best, best_it, ref = (np.inf, None, None), 0, np.inf
    for it in range(1, max_iter + 1):
        x = col.apply(s)
        y = row.apply(2.0 * x - s)
        f = y - x                                   # fixed-point residual of s -> s + y - x
        Dy, Df = (y, f) if unit_metric else (D * y, D * f)
        scale = max(1.0, float(np.abs(Dy).max(initial=0.0)))
        primal = float(np.abs(Df).max(initial=0.0)) / scale
        dual = rho * float(np.abs(Dy - Dy_prev).max(initial=0.0)) / scale if Dy_prev is not None else np.inf
        history.append(primal)
        if monitor is not None:
            monitor(it, D * x)
        if progress is not None:
            progress.update(it, left=_iterations_left(history, tol), detail=f"primal residual {primal:.1e} "
                                                                            f"(stops at {tol:g})")
        if primal < 0.5 * ref:
            best_it, ref = it, primal
        if primal < best[0]:
            best = (primal, x, y)
        if primal <= tol and dual <= tol:
            converged = True
            break
        Dy_prev = Dy
        g_s = s + f
        if memory > 0 and s_old is not None:
            j = head
            np.subtract(f, f_old, out=F_buf[j])
            np.subtract(s, s_old, out=SF_buf[j])
            SF_buf[j] += F_buf[j]
            count = min(count + 1, memory)
            head = (head + 1) % memory
        s_old, f_old = s, f
        if count:                                  # row j was written this iteration
            # the new Gram row and the right-hand side from one pass over F_buf
            prods = F_buf[:count] @ np.stack((f, F_buf[j]), axis=1)
            rhs = prods[:, 0]
            gram[j, :count] = prods[:, 1]
            gram[:count, j] = prods[:, 1]
            Gm = gram[:count, :count]
            reg = 1e-12 * np.trace(Gm) + 1e-300
            try:
                gamma = np.linalg.solve(Gm + reg * np.eye(count), rhs)
            except np.linalg.LinAlgError:
                gamma = np.linalg.lstsq(Gm, rhs, rcond=None)[0]
            s = g_s - gamma @ SF_buf[:count]
        else:
            s = g_s
        if it - best_it >= _STALL:
            break                                  # no progress: inconsistent equations, or round-off
        if it % 50 == 0 and len(history) > 100 and history[-1] > 0.9 * history[-50] and count:
            count = head = 0                       # stalled acceleration: restart the memory
    if not converged:
        primal, x, y = best[0], best[1], best[2]
    iterate = time.perf_counter() - t1
    z = D * x
    report = ADMMReport(iterations=it, primal_residual=primal, dual_residual=dual, converged=converged, rho=rho,
                        tol=tol, units={"column": col.n_units, "row": row.n_units},
                        classes={"column": col.n_classes, "row": row.n_classes}, setup_time=setup,
                        iterate_time=iterate, anderson_memory=memory, history=tuple(history))
    return z, report
