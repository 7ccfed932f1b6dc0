"""The local problems of one step of the output-feedback ADMM (admm.py): the step's equations and weights cut
into local problems (a column or a row of the maps each), grouped into classes of bit-for-bit equal data
(one factorization per class), and each class's affine map x = scale U'U s + g in factored form, batched
in chunks of bounded memory; a local problem whose own equations are inconsistent is the problem's
infeasibility (LocalInfeasible)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["build_step", "NoSharing", "LocalInfeasible"]

# classes with more members than this are applied by one matrix product each; smaller ones are batched
_LOOP_CLASS_MEMBERS = 8
# relative singular-value cut of the local constraint matrices (redundant equations)
_RANK_RTOL = 1e-11
# a local constraint matrix whose unpivoted QR triangle has |r_ii| within this ratio of the largest is taken
# to have full row rank (QR null space); below it the SVD decides the rank
_QR_RANK_RTOL = 1e-6
# the dense local matrices (and SVD factors) of one setup chunk: at most about this many bytes
_CHUNK_BYTES = 256 * 2**20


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


def build_step(unit_of_var: np.ndarray, E: sp.csr_array, e: np.ndarray, Hs: sp.coo_array | None,
                rho: float, shared_only: bool = False) -> _Step:
    """The local problems of one ADMM step, their classes (bit-for-bit equal data share one factorization)
    and their affine maps: `unit_of_var` (compact ids), `E` the step's equations (scaled, every row inside one
    unit), `Hs` the scaled weights (column step only: every entry inside one unit). `shared_only`: raise
    NoSharing when most local problems differ."""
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

    buckets = _buckets(nv, ne, reps, class_of, order, vstart, unit, tag, a, b, val, cstart,
                       rho if Hs is not None else None)
    return _Step(buckets=buckets, n_units=n_units, n_classes=int(reps.size))


def _buckets(nv, ne, reps, class_of, order, vstart, unit, tag, a, b, val, cstart, rho) -> list:
    """The step's _Buckets: the dense local data of each class representative (local problems of `nv[u]`
    variables and `ne[u]` equations; signature entries (unit, tag, a, b, val) from `cstart[u]` on), solved
    in chunks of equal sizes (the dense batch of local matrices and their SVDs is the setup's peak memory:
    a chunk bounds it); `rho` None: projections (the row step)."""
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
                scale, U, g = _local_maps(rep_units[pick], int(size), int(n_eq), unit, tag, a, b, val, cstart, rho)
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
    return buckets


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
