"""Batched column solves: columns whose local problems have the same shape are stacked and solved
together, one NumPy call per time step for the whole stack instead of one LAPACK call per column.

Scope: plants of the common structure (one state and at most one actuator per node, A coupling
only topology neighbours, B acting on its own node) with a finite support radius. Column j's local
problem then lives on the ball of radius rmax + 1 around node j, listed in canonical order (hop,
then index); two columns have the same *shape* when their balls have the same hop profile and
actuators at the same positions (their numbers may all differ, as on a jittered plant).

Each local problem  min z'Hz/2  s.t.  Cz = b  is solved through its Schur complement
S = C H^-1 C', which is block tridiagonal over the equations e = 0..E-1 (equation e couples
r_e, r_{e+1} and m_e), with blocks of the ball's size: a block-tridiagonal elimination over e,
batched over the stack. z = H^-1 C' lambda satisfies stationarity by construction, so a column
whose constraint residual passes the same round-off test as the per-column solve
(columns.feasibility_tolerance, relative to the column's scale) is its exact optimum; any column
that fails it (redundant or inconsistent constraints, a singular weight block, overflow) is redone
by the per-column solver, whose rank-revealing path gives the optimum or the verdict "infeasible".
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.synthesis.classes import canonical_balls
from mesocircuit.synthesis.columns import (FEASIBILITY_FACTOR, ColumnContext, assemble_column,
                                           solve_column_kkt)

__all__ = ["BallLayout", "ball_layout", "batched_context", "plan_batches", "solve_batch", "solve_columns",
           "solve_columns_one_by_one"]

# entries of the largest per-step block stack kept in memory by one batch (about 32 MB of float64)
_BATCH_ENTRIES = 4 * 10**6
_MAX_BATCH = 2048


class BallLayout:
    """`ball[j]` lists node j's ball (radius rmax + 1) in canonical order, padded with -1; `hop[j]`
    the matching hops (-1 for padding); `actuator_at[v]` the actuator at node v (-1: none)."""

    def __init__(self, ball: np.ndarray, hop: np.ndarray, actuator_at: np.ndarray):
        self.ball, self.hop, self.actuator_at = ball, hop, actuator_at

    def __reduce__(self):
        return BallLayout, (self.ball, self.hop, self.actuator_at)


def ball_layout(plant, wide_hops: sp.csr_array, actuator_at: np.ndarray) -> BallLayout:
    """Canonical balls from a hop table (hop + 1 stored) of radius rmax + 1; `actuator_at` comes from
    the structure test (synthesis.classes.simple_structure)."""
    ball, hop = canonical_balls(wide_hops)
    return BallLayout(ball, hop, np.asarray(actuator_at, dtype=np.int64))


def batched_context(ctx: ColumnContext, plant, wide_hops: sp.csr_array) -> ColumnContext:
    """`ctx` with a ball layout attached when the plant's structure allows batched solves (see the
    module docstring); otherwise `ctx` unchanged (every column is then solved on its own)."""
    from dataclasses import replace

    from mesocircuit.synthesis.classes import simple_structure

    if not np.isfinite(ctx.radius_R.max()):
        return ctx
    actuator_at = simple_structure(plant)
    if actuator_at is None:
        return ctx
    return replace(ctx, layout=ball_layout(plant, wide_hops, actuator_at))


def solve_columns(ctx: ColumnContext, columns: np.ndarray):
    """Triplets (kind, k, row, col, value) for `columns`: batched when `ctx` carries a layout (the
    columns then form one batch of a single shape, as `plan_batches` cuts them), else one by one."""
    if ctx.layout is None:
        return solve_columns_one_by_one(ctx, columns)
    return solve_batch(ctx, ctx.layout, columns)


def plan_batches(layout: BallLayout, columns: np.ndarray, T: int) -> list[np.ndarray]:
    """Columns grouped by shape and cut into batches whose size depends only on the shape (never on
    the number of workers), so every backend computes every column with the same bits."""
    columns = np.asarray(columns, dtype=np.int64)
    if columns.size == 0:
        return []
    ball = layout.ball[columns]
    has_act = np.where(ball >= 0, layout.actuator_at[np.maximum(ball, 0)] >= 0, False)
    key = np.hstack([layout.hop[columns].astype(np.int16), has_act.astype(np.int16)])
    _, first, group = np.unique(key, axis=0, return_index=True, return_inverse=True)
    group = group.ravel()
    batches = []
    for g in np.argsort(first):
        members = columns[group == g]
        nl = int(np.count_nonzero(layout.hop[members[0]] >= 0))
        size = int(max(16, min(_MAX_BATCH, _BATCH_ENTRIES // (nl * nl * (T + 1)))))
        batches += [members[i:i + size] for i in range(0, members.size, size)]
    return batches


def _lookup(mat: sp.csr_array, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    vals = np.asarray(mat[rows.ravel(), cols.ravel()]).ravel()
    return vals.reshape(rows.shape)


def _pair_block(mat: sp.csr_array, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(batch, |left|, |right|) stack of mat[left[c, a], right[c, b]]."""
    rows = np.repeat(left[:, :, None], right.shape[1], axis=2)
    cols = np.repeat(right[:, None, :], left.shape[1], axis=1)
    return _lookup(mat, rows, cols)


def _inverse_blocks(weight: np.ndarray, support: list[np.ndarray]) -> list[np.ndarray | None]:
    """H^-1 per step: inv(2 W[S_k, S_k]) stacked over the batch, cached per distinct support.
    Raises LinAlgError when a block is not positive definite (the caller falls back)."""
    cache, out = {}, []
    for idx in support:
        if idx.size == 0:
            out.append(None)
            continue
        key = idx.tobytes()
        if key not in cache:
            block = 2.0 * weight[:, idx][:, :, idx]
            np.linalg.cholesky(block)  # positive definite, or LinAlgError
            cache[key] = np.linalg.inv(block)
        out.append(cache[key])
    return out


def solve_batch(ctx: ColumnContext, layout: BallLayout, columns: np.ndarray):
    """Solve a batch of same-shape columns; return (kind, k, row, col, value) triplets with the same
    variables (every support entry) as the per-column solver. A column whose constraint residual is
    not round-off (columns.feasibility_tolerance, column by column) is redone by the per-column solver."""
    from mesocircuit.core.threads import one_blas_thread

    columns = np.asarray(columns, dtype=np.int64)
    with one_blas_thread():  # one BLAS thread: identical bits whichever process runs the batch
        try:
            with np.errstate(all="ignore"):  # overflow on ill-scaled input: the per-column path reports it
                trip, residual, tolerance = _solve_stack(ctx, layout, columns)
        except np.linalg.LinAlgError:
            return solve_columns_one_by_one(ctx, columns)
        bad = ~(residual <= tolerance)  # NaN fails too
        if not np.any(bad):
            return trip
        keep = ~np.isin(trip[3], columns[bad])
        redo = solve_columns_one_by_one(ctx, columns[bad])
    return tuple(np.concatenate([t[keep], r]) for t, r in zip(trip, redo))


def solve_columns_one_by_one(ctx: ColumnContext, columns: np.ndarray):
    """The per-column path: assemble each local problem and solve it exactly (columns.solve_column_kkt)."""
    from mesocircuit.core.threads import one_blas_thread

    kinds, ks, rows, cols, vals = [], [], [], [], []
    with one_blas_thread():
        for j in columns:
            local = assemble_column(ctx, int(j))
            z = solve_column_kkt(local)
            kinds.append(local.var_kind)
            ks.append(local.var_k)
            rows.append(local.var_row)
            cols.append(np.full(z.size, j, dtype=np.int64))
            vals.append(z)
    return (np.concatenate(kinds), np.concatenate(ks), np.concatenate(rows), np.concatenate(cols),
            np.concatenate(vals))


def _solve_stack(ctx: ColumnContext, layout: BallLayout, columns: np.ndarray):
    T, fir = ctx.T, ctx.fir
    hop = layout.hop[columns[0]]
    nl = int(np.count_nonzero(hop >= 0))
    hop = hop[:nl].astype(float)
    ball = layout.ball[columns][:, :nl]                       # (b, nl) node = state
    act_pos = np.flatnonzero(layout.actuator_at[ball[0]] >= 0)
    acts = layout.actuator_at[ball[:, act_pos]]               # (b, na)
    nb = columns.size

    S = [np.flatnonzero(hop <= ctx.radius_R[k]) if k > 0 else np.zeros(0, np.int64) for k in range(T + 1)]
    act_hop = hop[act_pos]
    allowed = act_hop[None, :] <= ctx.radius_M[:, None]                  # (T+1, na)
    if ctx.problem is not None:  # sensing delay: M(k) waits for delta-hat to arrive (same rule as columns.py)
        allowed &= ctx.problem.sensing_allows(np.arange(T + 1)[:, None], act_hop[None, :])
    U = [np.flatnonzero(allowed[k]) for k in range(T + 1)]
    A_loc = _pair_block(ctx.A_csr, ball, ball)                # (b, nl, nl)
    B_loc = _pair_block(ctx.B_csr, ball, acts) if act_pos.size else np.zeros((nb, nl, 0))
    Dr = _inverse_blocks(_pair_block(ctx.Q, ball, ball), S)
    Dm = _inverse_blocks(_pair_block(ctx.Ru, acts, acts), U) if act_pos.size else [None] * (T + 1)

    E = T + (1 if fir else 0)
    last = E - 1
    # equation e:  [e < T] r_{e+1} + sign_e (A r_e [e >= 1] + B m_e) = e_j [e = 0],  sign -1 (e < T), +1 (FIR)
    Ae, Be = [None] * E, [None] * E
    for e in range(E):
        sign = -1.0 if e < T else 1.0
        if 1 <= e <= last and S[e].size:
            Ae[e] = sign * A_loc[:, :, S[e]]
        if Dm[e] is not None:
            Be[e] = sign * B_loc[:, :, U[e]]
    system = _Dual(nb, nl, T, S, Ae, Be, Dr, Dm)
    rhs = [np.zeros((nb, nl)) for _ in range(E)]
    rhs[0][:, 0] = 1.0                                        # position 0 of the ball is node j itself
    # |C|_inf per column (the largest absolute row sum over the equations), for the round-off test
    row_sum = np.ones((nb, nl))
    for e in range(E):
        total = np.ones((nb, nl))
        for block in (Ae[e], Be[e]):
            if block is not None:
                total = total + np.abs(block).sum(axis=2)
        row_sum = np.maximum(row_sum, total)
    c_norm = row_sum.max(axis=1)

    # proximal iterative refinement: lambda += (S + delta)^-1 (b - C z(lambda)); for consistent
    # constraints (redundant rows are common at the support's edge) z(lambda) converges to the optimum
    lam = [np.zeros((nb, nl)) for _ in range(E)]
    res = rhs
    best = np.full(nb, np.inf)
    for _ in range(_REFINE_STEPS):
        step = system.solve(res)
        lam = [a + b for a, b in zip(lam, step)]
        r, m = system.primal(lam)
        res = [b - c for b, c in zip(rhs, system.apply(r, m))]
        residual = np.max([np.abs(x).max(axis=1) for x in res], axis=0)
        z_norm = np.max([np.abs(x).max(axis=1, initial=0.0) for x in r + m if x is not None], axis=0)
        scale = c_norm * z_norm + 1.0                           # columns.constraint_scale, |b|_inf = 1
        if np.all(residual <= _REFINED * _EPS * scale) or not np.any(residual < 0.5 * best):
            break
        best = np.minimum(best, residual)

    # triplets: (kind, k, row, col, value), every support entry of every column
    kinds, ks, rows, cols, vals = [], [], [], [], []
    for kind, parts, index, rowmap in ((0, r, S, ball), (1, m, U, acts)):
        for k in range(T + 1):
            if parts[k] is None:
                continue
            width = index[k].size
            kinds.append(np.full(nb * width, kind, dtype=np.int8))
            ks.append(np.full(nb * width, k, dtype=np.int64))
            rows.append(rowmap[:, index[k]].ravel())
            cols.append(np.repeat(columns, width))
            vals.append(parts[k].ravel())
    trip = (np.concatenate(kinds), np.concatenate(ks), np.concatenate(rows), np.concatenate(cols),
            np.concatenate(vals))
    return trip, residual, FEASIBILITY_FACTOR * _EPS * scale


# refinement stops once every constraint residual is within this many epsilons of its column's
# scale (a hundredth of the acceptance test), or stops improving
_REFINED = 10.0
_EPS = float(np.finfo(float).eps)
_REFINE_STEPS = 8
_DELTA = 1e-11  # proximal regularization, relative to each row's diagonal of S


class _Dual:
    """The batched Schur complement S = C H^-1 C' (block tridiagonal over equations), factored once
    with a relative proximal shift; `solve` applies (S + delta)^-1, `primal` maps lambda to
    z = H^-1 C' lambda, `apply` computes C z. All arrays are stacks over the batch."""

    def __init__(self, nb, nl, T, S, Ae, Be, Dr, Dm):
        self.nb, self.nl, self.T, self.S, self.Ae, self.Be, self.Dr, self.Dm = nb, nl, T, S, Ae, Be, Dr, Dm
        E = len(Ae)
        lanes = np.arange(nl)
        self.AeT = [None if a is None else _t(a) for a in Ae]
        self.BeT = [None if b is None else _t(b) for b in Be]
        self.lower, self.inv, self.gain = [None] * E, [None] * E, [None] * E
        for e in range(E):
            D = np.zeros((nb, nl, nl))
            if e + 1 <= T and S[e + 1].size:
                D[:, S[e + 1][:, None], S[e + 1][None, :]] += Dr[e + 1]
            if Ae[e] is not None:
                D += (Ae[e] @ Dr[e]) @ self.AeT[e]
            if Be[e] is not None:
                D += (Be[e] @ Dm[e]) @ self.BeT[e]
            diag = D[:, lanes, lanes]
            # a row no variable enters (all zero, right-hand side zero) gets multiplier 0
            D[:, lanes, lanes] = np.where(diag == 0.0, 1.0, diag * (1.0 + _DELTA))
            if e > 0:
                low = np.zeros((nb, nl, nl))  # S_{e, e-1}: only r_e is shared (identity in e-1, A in e)
                if Ae[e] is not None:
                    low[:, :, S[e]] = Ae[e] @ Dr[e]
                self.lower[e] = low
                self.gain[e - 1] = self.inv[e - 1] @ _t(low)
                D = D - low @ self.gain[e - 1]
            self.inv[e] = np.linalg.inv(D)

    def solve(self, rhs):
        E = len(rhs)
        g = [None] * E
        for e in range(E):
            b = rhs[e] if e == 0 else rhs[e] - _mv(self.lower[e], g[e - 1])
            g[e] = _mv(self.inv[e], b)
        lam = [None] * E
        lam[E - 1] = g[E - 1]
        for e in range(E - 2, -1, -1):
            lam[e] = g[e] - _mv(self.gain[e], lam[e + 1])
        return lam

    def primal(self, lam):
        T, S, E = self.T, self.S, len(lam)
        r, m = [None] * (T + 1), [None] * (T + 1)
        for k in range(1, T + 1):
            if S[k].size:
                g = lam[k - 1][:, S[k]]
                if k < E and self.Ae[k] is not None:
                    g = g + _mv(self.AeT[k], lam[k])
                r[k] = _mv(self.Dr[k], g)
        for k in range(T + 1):
            if self.Dm[k] is not None:
                m[k] = _mv(self.Dm[k], _mv(self.BeT[k], lam[k])) if k < E and self.Be[k] is not None \
                    else np.zeros((self.nb, self.Dm[k].shape[1]))
        return r, m

    def apply(self, r, m):
        out = []
        for e in range(len(self.Ae)):
            res = np.zeros((self.nb, self.nl))
            if e + 1 <= self.T and self.S[e + 1].size:
                res[:, self.S[e + 1]] += r[e + 1]
            if self.Ae[e] is not None:
                res += _mv(self.Ae[e], r[e])
            if self.Be[e] is not None:
                res += _mv(self.Be[e], m[e])
            out.append(res)
        return out


def _mv(mats: np.ndarray, vecs: np.ndarray) -> np.ndarray:
    return (mats @ vecs[:, :, None])[:, :, 0]


def _t(mats: np.ndarray) -> np.ndarray:
    """Contiguous transpose of a stack (matmul on strided views takes a slow path)."""
    return np.ascontiguousarray(mats.transpose(0, 2, 1))
