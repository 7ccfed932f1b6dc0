"""Columns with identical local problems share one solve.

Column j's problem is determined by the plant data on the ball of radius (largest support radius + 1)
around j's node: hops, A, Q, B and R_u restricted to it. Listing the ball in a canonical order
(hop, then index) turns "identical problem" into "identical numbers": columns whose signatures are
equal are solved once and the solution is relabeled (an exact permutation, not an approximation).
On homogeneous networks (rings, grids, uniform weights) a handful of solves serve 10^4 columns; on
heterogeneous ones every column is its own class and nothing changes.

The signature is built vectorized for all columns at once, for the common structure (one state and
at most one actuator per node, A coupling only topology neighbours, B acting only on its own node);
other plants get one class per column.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.synthesis.hops import node_hops
from mesocircuit.synthesis.plant import Plant

__all__ = ["ColumnClasses", "column_classes", "expand_solutions", "expand_representatives", "simple_structure"]

# entries of the (columns x ball^2) signatures above which classes are not computed (time bound;
# memory is bounded by computing them _BLOCK_ENTRIES at a time)
_SIGNATURE_LIMIT = 5 * 10**8
_BLOCK_ENTRIES = 2**22
# a first block of at least this many columns with pairwise different signatures: one class per column
_HETEROGENEOUS_SAMPLE = 1024


@dataclass(frozen=True, eq=False)
class ColumnClasses:
    """`representative[c]` is the column solved for class c, `class_of[j]` the class of column j;
    `ball[j]` lists node j's ball in canonical order (row-aligned, padded with -1) so positions can
    be carried from a representative to every member."""

    representative: np.ndarray
    class_of: np.ndarray
    ball: np.ndarray | None
    actuator_at: np.ndarray | None

    @property
    def n_classes(self) -> int:
        return int(self.representative.size)


def _one_class_per_column(n: int) -> ColumnClasses:
    return ColumnClasses(representative=np.arange(n), class_of=np.arange(n), ball=None, actuator_at=None)


def simple_structure(plant: Plant) -> np.ndarray | None:
    """Actuator at each node (-1: none) when the plant has the structure the signature assumes."""
    n, m = plant.n_states, plant.n_inputs
    if plant.n_nodes != n or not np.array_equal(plant.state_node, np.arange(n)):
        return None
    if unique(plant.actuator_node).size != m:
        return None
    B = sp.coo_array(plant.B)
    if np.any(B.row != plant.actuator_node[B.col]):
        return None
    A = sp.coo_array(plant.A)
    off = A.row != A.col
    if np.any(off):
        # every coupling between two nodes must run along an edge of the topology (states are nodes here)
        if not np.all(plant.adjacency[A.row[off], A.col[off]]):
            return None
    act_at = np.full(n, -1, dtype=np.int64)
    act_at[plant.actuator_node] = np.arange(m)
    return act_at


def canonical_balls(table: sp.csr_array) -> tuple[np.ndarray, np.ndarray]:
    """Each row's ball from a hop table (hop + 1 stored) in canonical order (by hop, then index),
    padded with -1: (`ball[j]` the members, `hop[j]` their hops). Shared by the column classes and
    the batched solver's layout."""
    n = table.shape[0]
    sizes = np.diff(table.indptr)
    row_of = np.repeat(np.arange(n), sizes)
    hops = table.data.astype(np.int64) - 1
    order = np.lexsort((table.indices, hops, row_of))
    width = int(sizes.max(initial=0))
    pos = np.arange(order.size) - np.repeat(table.indptr[:-1], sizes)
    ball = np.full((n, width), -1, dtype=np.int64)
    hop = np.full((n, width), -1, dtype=np.int64)
    ball[row_of, pos] = table.indices[order]
    hop[row_of, pos] = hops[order]
    return ball, hop


def column_classes(plant: Plant, Q: sp.csr_array, Ru: sp.csr_array, radius: float,
                   table: sp.csr_array | None = None) -> ColumnClasses:
    """Group columns whose local problems are identical (see module docstring). `table` may pass a
    hop table (hop + 1 stored) covering at least radius + 1 hops; a wider one only makes the
    signature longer (classes can only get finer, never wrong).

    Signatures are built in blocks of columns and grouped by two 64-bit hashes of their bits, then
    every member of a group is compared with its representative entry by entry: a member that
    differs (a hash collision) becomes a class of its own, so classes are exact whatever the hashes
    do. Memory is one block's signatures, not the whole (columns x ball^2) table."""
    n = plant.n_states
    act_at = simple_structure(plant) if np.isfinite(radius) else None
    if act_at is None:
        return _one_class_per_column(n)
    if table is None:
        table = node_hops(plant, radius + 1)
    sizes = np.diff(table.indptr)
    if n * int(sizes.max()) ** 2 > _SIGNATURE_LIMIT:
        return _one_class_per_column(n)  # balls too large for a cheap signature; solve every column
    ball, ball_hop = canonical_balls(table)
    signature = _Signature(plant, Q, Ru, ball, ball_hop, sizes, act_at)
    block = max(1, _BLOCK_ENTRIES // signature.width)
    salt = np.random.default_rng(0x5EED).integers(1, 2**63, size=(signature.width, 2), dtype=np.uint64) | 1
    keys = np.empty((n, 2), dtype=np.uint64)
    for j0 in range(0, n, block):
        keys[j0:j0 + block] = _bits(signature.rows(np.arange(j0, min(n, j0 + block)))) @ salt
        if j0 == 0 and n > block >= _HETEROGENEOUS_SAMPLE and _key_runs(keys[:block])[1].all():
            # no two of the first block's columns alike (a jittered plant): sharing would save
            # nothing, and the remaining signatures would cost seconds at 10^5 columns
            return _one_class_per_column(n)
    order, new = _key_runs(keys)
    group = np.empty(n, dtype=np.int64)
    group[order] = np.cumsum(new) - 1
    rep_of_group = order[new]                       # the smallest column of each group (stable order)
    rep = rep_of_group[group]
    # exact check of every member against its representative; a differing member stands alone
    members = np.flatnonzero(rep != np.arange(n))
    for i0 in range(0, members.size, block):
        part = members[i0:i0 + block]
        same = np.all(_bits(signature.rows(part)) == _bits(signature.rows(rep[part])), axis=1)
        rep[part[~same]] = part[~same]
    first = unique(rep)
    # number classes by their first column so the solve order is the column order
    class_of = np.searchsorted(first, rep)
    return ColumnClasses(representative=first, class_of=class_of, ball=ball, actuator_at=act_at)


class _Signature:
    """Per column: ball hops and size, then A, Q, B and R_u restricted to the canonical ball."""

    def __init__(self, plant, Q, Ru, ball, ball_hop, sizes, act_at):
        self.ball, self.ball_hop, self.sizes, self.act_at = ball, ball_hop, sizes, act_at
        self.A, self.B = sp.csr_array(plant.A), sp.csr_array(plant.B)
        self.Q, self.Ru = sp.csr_array(Q), sp.csr_array(Ru)
        w = ball.shape[1]
        self.width = w + 1 + 2 * w * w + 2 * w + w * w

    def rows(self, cols: np.ndarray) -> np.ndarray:
        ball = self.ball[cols]
        width = ball.shape[1]
        valid = ball >= 0
        safe = np.where(valid, ball, 0)
        a_i = np.repeat(safe, width, axis=1)                        # (columns, width^2) pairs (a, b)
        b_i = np.tile(safe, (1, width))
        pair_valid = np.repeat(valid, width, axis=1) & np.tile(valid, (1, width))
        act = np.where(valid, self.act_at[safe], -1)
        has_act = act >= 0
        b_val = np.where(has_act, _lookup(self.B, safe, np.where(has_act, act, 0)), 0.0)
        act_a = np.repeat(act, width, axis=1)
        act_b = np.tile(act, (1, width))
        both = (act_a >= 0) & (act_b >= 0)
        ru_val = np.where(both, _lookup(self.Ru, np.where(both, act_a, 0), np.where(both, act_b, 0)), 0.0)
        feats = [self.ball_hop[cols].astype(float), self.sizes[cols, None].astype(float),
                 np.where(pair_valid, _lookup(self.A, a_i, b_i), 0.0),
                 np.where(pair_valid, _lookup(self.Q, a_i, b_i), 0.0),
                 has_act.astype(float), b_val, ru_val]
        return np.hstack(feats)


def _key_runs(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of `keys` sorted (ties by row index, so each run starts at its smallest row), and
    whether each sorted row starts a new run of equal keys."""
    order = np.lexsort((np.arange(keys.shape[0]), keys[:, 1], keys[:, 0]))
    return order, np.r_[True, np.any(keys[order[1:]] != keys[order[:-1]], axis=1)]


def _bits(signature: np.ndarray) -> np.ndarray:
    """The signature's float64 bits as uint64 (-0.0 folded onto 0.0, so equal numbers have equal bits)."""
    return np.ascontiguousarray(signature + 0.0).view(np.uint64)


def _lookup(mat: sp.csr_array, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """mat[rows, cols] elementwise for 2-D index arrays (0 where no entry is stored)."""
    vals = np.asarray(mat[rows.ravel(), cols.ravel()]).ravel()
    return vals.reshape(rows.shape)


def expand_solutions(classes: ColumnClasses, plant: Plant, solved: dict[int, tuple]) -> tuple:
    """Triplets (kind, k, row, col, value) for every column from its class representative's solution.

    `solved[c]` holds the representative's (kind, k, row, value) with global row indices."""
    if classes.ball is None:
        parts = [(kind, k, row, np.full(row.size, classes.representative[c], dtype=np.int64), val)
                 for c, (kind, k, row, val) in solved.items()]
        return tuple(np.concatenate(p) for p in zip(*parts))
    ball, act_at = classes.ball, classes.actuator_at
    out = []
    for c, (kind, k, row, val) in solved.items():
        rep = int(classes.representative[c])
        members = np.flatnonzero(classes.class_of == c)
        node = np.where(kind == 0, row, plant.actuator_node[np.where(kind == 1, row, 0)])
        where = np.argsort(ball[rep])
        position = where[np.searchsorted(ball[rep], node, sorter=where)]
        member_node = ball[members][:, position]                   # (members, vars)
        member_row = np.where(kind[None, :] == 0, member_node, act_at[member_node])
        count = members.size
        out.append((np.tile(kind, count), np.tile(k, count), member_row.ravel(),
                    np.repeat(members, kind.size), np.tile(val, count)))
    return tuple(np.concatenate(p) for p in zip(*out))


def expand_representatives(classes: ColumnClasses, plant: Plant, reps, triplets: tuple) -> tuple:
    """Triplets (kind, k, row, col, value) of the representatives' solves (`reps`, one per class) expanded
    to every column (unchanged when every column is its own class)."""
    if classes.n_classes >= classes.class_of.size:
        return triplets
    kind, k, row, col, val = triplets
    order = np.argsort(col, kind="stable")
    kind, k, row, col, val = kind[order], k[order], row[order], col[order], val[order]
    bounds = np.searchsorted(col, reps)
    ends = np.r_[bounds[1:], col.size]
    solved = {int(classes.class_of[r]): (kind[s:e], k[s:e], row[s:e], val[s:e]) for r, s, e in zip(reps, bounds, ends)}
    return expand_solutions(classes, plant, solved)
