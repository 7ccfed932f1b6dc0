"""Output feedback's unknowns and constraints (conventions section 9): the supports of R(k), N(k), M(k), L(k)
and the equality-constrained least-squares problem (minimize z' H z subject to C z = b) they assemble into,
with the read-back of a solution vector into the four maps.

Index shift as in section 3: x(t) = sum_k R(k) w(t-k) + N(k) v(t-k), u(t) = sum_k M(k) w(t-k) + L(k) v(t-k),
so R(0) = N(0) = M(0) = 0 and L(0) (u(t) reads y(t)) may be nonzero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.synthesis.outfb.measurement import Measurement
from mesocircuit.synthesis.hops import receiver_hops
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem, comm_latency, support_radius

__all__ = ["FAMILIES", "OutputFeedbackSupports", "supports", "QPData", "EQUATION_NAMES", "assemble",
           "maps_from_vector"]

FAMILIES = ("R", "N", "M", "L")


@dataclass(frozen=True, eq=False)
class OutputFeedbackSupports:
    """Allowed entries of R(k), N(k), M(k), L(k): `entries[f][k]` = (rows, cols) int64 arrays (sorted
    row-major), f in FAMILIES; `radius[f]` the hop radius per k (-1: nothing allowed)."""

    entries: dict
    radius: dict
    shapes: dict

    def mask(self, family: str, k: int) -> sp.csr_array:
        rows, cols = self.entries[family][k]
        return sp.csr_array((np.ones(rows.size, dtype=bool), (rows, cols)), shape=self.shapes[family])

    def count(self) -> int:
        return int(sum(rows.size for f in FAMILIES for rows, _ in self.entries[f]))


def _pairs_within(node_hops: sp.csr_array, row_node: np.ndarray, col_node: np.ndarray):
    """(row index, col index, hop) of every (row, col) pair whose nodes lie within the table's radius."""
    table = sp.csr_array(node_hops[row_node][:, col_node]).tocoo()
    order = np.lexsort((table.col, table.row))
    return (table.row[order].astype(np.int64), table.col[order].astype(np.int64),
            table.data[order].astype(np.int64) - 1)


def supports(plant: Plant, problem: SynthesisProblem, meas: Measurement) -> OutputFeedbackSupports:
    """Section 9's supports: R(k), N(k), M(k) by hop <= r(k) = min(d, floor(c (k - a))) (M also
    k - 1 >= s + lambda(hop)); L(k) by hop <= min(d + 1, floor(c (k + 1 - a))) and k >= s + lambda(hop).
    R(0) = N(0) = M(0) = 0."""
    T, d, c, a, s = problem.T, problem.locality, problem.comm_speed, problem.act_delay, problem.sense_delay
    ks = np.arange(T + 1)
    r = support_radius(ks, d, c, a)
    rL = support_radius(ks + 1, None if d is None else d + 1, c, a)
    rmax = float(max(r.max(), rL.max()))
    node_hops = receiver_hops(plant, problem.directed, rmax if np.isfinite(rmax) else None)  # [row node, col node]
    sn, an, qn = plant.state_node, plant.actuator_node, meas.sensor_node
    pairs = {"R": _pairs_within(node_hops, sn, sn), "N": _pairs_within(node_hops, sn, qn),
             "M": _pairs_within(node_hops, an, sn), "L": _pairs_within(node_hops, an, qn)}
    radius = {"R": r.copy(), "N": r.copy(), "M": r.copy(), "L": rL.copy()}
    for f in ("R", "N", "M"):
        radius[f][0] = -1.0
    entries = {}
    for f in FAMILIES:
        rows, cols, hops = pairs[f]
        per_k = []
        for k in ks:
            keep = hops <= radius[f][k]
            if s and f in ("M", "L"):  # with s = 0 the radius rule already implies these lags
                lag = comm_latency(hops, c, a) + s
                keep &= (k - 1 >= lag) if f == "M" else (k >= lag)
            per_k.append((rows[keep], cols[keep]))
        entries[f] = per_k
    shapes = {"R": (plant.n_states, plant.n_states), "N": (plant.n_states, meas.n_sensors),
              "M": (plant.n_inputs, plant.n_states), "L": (plant.n_inputs, meas.n_sensors)}
    return OutputFeedbackSupports(entries=entries, radius=radius, shapes=shapes)


# ------------------------------------------------------------------ the QP: minimize z' H z subject to C z = b

@dataclass(frozen=True, eq=False)
class QPData:
    """The output-feedback problem as one equality-constrained least-squares: z stacks every support
    entry of R, N, M, L (family, k, row, col); `H` (symmetric PSD) weighs them, `C z = b` is section 9's
    feasibility; `eq_family`/`eq_k` say which equation block (0 col R-M, 1 col N-L, 2 row R-N, 3 row M-L,
    4 R(1) = I) and step each row of C belongs to, `eq_row`/`eq_col` its matrix entry."""

    H: sp.csr_array
    C: sp.csr_array
    b: np.ndarray
    var_family: np.ndarray
    var_k: np.ndarray
    var_row: np.ndarray
    var_col: np.ndarray
    eq_family: np.ndarray
    eq_k: np.ndarray
    eq_row: np.ndarray
    eq_col: np.ndarray
    T: int

    @property
    def n_vars(self) -> int:
        return self.var_k.size


EQUATION_NAMES = ("column R-M: R(k+1) = A R(k) + B M(k)", "column N-L: N(k+1) = A N(k) + B L(k)",
                  "row R-N: R(k+1) = R(k) A + N(k) C", "row M-L: M(k+1) = M(k) A + L(k) C", "R(1) = I")


def _csc_expand(mat_csc: sp.csc_array, idx: np.ndarray):
    """For each position in `idx` (a column of mat), the (repeat position, row, value) of its entries."""
    starts, stops = mat_csc.indptr[idx], mat_csc.indptr[idx + 1]
    counts = (stops - starts).astype(np.int64)
    total = int(counts.sum())
    pos = np.repeat(np.arange(idx.size), counts)
    flat = np.repeat(starts - np.cumsum(np.r_[0, counts[:-1]]), counts) + np.arange(total)
    return pos, mat_csc.indices[flat].astype(np.int64), mat_csc.data[flat]


def assemble(plant: Plant, problem: SynthesisProblem, meas: Measurement, sup: OutputFeedbackSupports,
             Q: sp.csr_array, Ru: sp.csr_array) -> QPData:
    """Build H, C, b of the whole problem, vectorized per (equation block, k)."""
    T = problem.T
    n, m, p = plant.n_states, plant.n_inputs, meas.n_sensors
    A, B, Cm = sp.csr_array(plant.A), sp.csr_array(plant.B), meas.C
    # variables, ordered (family, k, row, col)
    fam, kk, rows, cols = [], [], [], []
    for fi, f in enumerate(FAMILIES):
        for k in range(T + 1):
            r, c = sup.entries[f][k]
            fam.append(np.full(r.size, fi, np.int8))
            kk.append(np.full(r.size, k, np.int32))
            rows.append(r)
            cols.append(c)
    var_family, var_k = np.concatenate(fam), np.concatenate(kk)
    var_row, var_col = np.concatenate(rows), np.concatenate(cols)
    offsets = {}
    start = 0
    for fi, f in enumerate(FAMILIES):
        for k in range(T + 1):
            size = sup.entries[f][k][0].size
            offsets[f, k] = (start, start + size)
            start += size
    n_vars = start

    def block(f, k):
        if k < 0 or k > T:
            return None
        s, e = offsets[f, k]
        return np.arange(s, e), var_row[s:e], var_col[s:e]

    # a term: (sign, family, k, how, matrix); how = "id", "left" (matrix @ X) or "right" (X @ matrix)
    left = {"A": sp.csc_array(A), "B": sp.csc_array(B)}
    right = {"A": sp.csc_array(A.T), "C": sp.csc_array(Cm.T)}  # X @ mat: entries of column l of mat.T = row l

    def contributions(terms):
        out_r, out_c, out_v, out_x = [], [], [], []
        for sign, f, k, how, name in terms:
            blk = block(f, k)
            if blk is None or blk[0].size == 0:
                continue
            idx, r, c = blk
            if how == "id":
                out_r.append(r), out_c.append(c), out_v.append(idx), out_x.append(np.full(idx.size, sign))
            elif how == "left":  # (mat X)[i, j] += mat[i, l] X[l, j]
                pos, i, val = _csc_expand(left[name], r)
                out_r.append(i), out_c.append(c[pos]), out_v.append(idx[pos]), out_x.append(sign * val)
            else:  # (X mat)[i, j] += X[i, l] mat[l, j]; mat.T's column l lists row l of mat
                pos, j, val = _csc_expand(right[name], c)
                out_r.append(r[pos]), out_c.append(j), out_v.append(idx[pos]), out_x.append(sign * val)
        if not out_r:
            return None
        return tuple(np.concatenate(x) for x in (out_r, out_c, out_v, out_x))

    blocks = []  # (family id, k, n_cols of the equation matrix, terms, rhs identity?)
    last = T if problem.fir else T - 1
    for k in range(1, last + 1):
        blocks.append((0, k, n, [(1.0, "R", k + 1, "id", None), (-1.0, "R", k, "left", "A"),
                                 (-1.0, "M", k, "left", "B")], False))
        blocks.append((2, k, n, [(1.0, "R", k + 1, "id", None), (-1.0, "R", k, "right", "A"),
                                 (-1.0, "N", k, "right", "C")], False))
    for k in range(0, last + 1):
        blocks.append((1, k, p, [(1.0, "N", k + 1, "id", None), (-1.0, "N", k, "left", "A"),
                                 (-1.0, "L", k, "left", "B")], False))
        blocks.append((3, k, n, [(1.0, "M", k + 1, "id", None), (-1.0, "M", k, "right", "A"),
                                 (-1.0, "L", k, "right", "C")], False))
    blocks.append((4, 1, n, [(1.0, "R", 1, "id", None)], True))

    tri_r, tri_c, tri_v = [], [], []
    eq_fam, eq_k, eq_row, eq_col, rhs = [], [], [], [], []
    n_eq = 0
    for fid, k, width, terms, identity in blocks:
        got = contributions(terms)
        if got is None:
            continue
        i, j, v, x = got
        key = i * width + j
        ukeys, inverse = np.unique(key, return_inverse=True)
        tri_r.append(n_eq + inverse), tri_c.append(v), tri_v.append(x)
        er, ec = ukeys // width, ukeys % width
        eq_fam.append(np.full(ukeys.size, fid, np.int8)), eq_k.append(np.full(ukeys.size, k, np.int32))
        eq_row.append(er), eq_col.append(ec)
        rhs.append((er == ec).astype(float) if identity else np.zeros(ukeys.size))
        n_eq += ukeys.size
    Cmat = sp.csr_array((np.concatenate(tri_v), (np.concatenate(tri_r), np.concatenate(tri_c))),
                        shape=(n_eq, n_vars))
    Cmat.sum_duplicates()
    Cmat.eliminate_zeros()
    H = _weights(var_family, var_k, var_row, var_col, Q, Ru, meas, T)
    return QPData(H=H, C=Cmat, b=np.concatenate(rhs), var_family=var_family, var_k=var_k, var_row=var_row,
                  var_col=var_col, eq_family=np.concatenate(eq_fam), eq_k=np.concatenate(eq_k),
                  eq_row=np.concatenate(eq_row), eq_col=np.concatenate(eq_col), T=T)


def _weights(var_family, var_k, var_row, var_col, Q, Ru, meas, T) -> sp.csr_array:
    """H with z' H z = sigma_w^2 (||Q^1/2 R||^2 + ||Ru^1/2 M||^2) + sigma_v^2 (||Q^1/2 N||^2 + ||Ru^1/2 L||^2):
    entry (u, v) = sigma^2 W[row_u, row_v] for two entries of the same family, k and column."""
    sigma2 = np.array([meas.sigma_w ** 2, meas.sigma_v ** 2, meas.sigma_w ** 2, meas.sigma_v ** 2])
    n_vars = var_k.size
    width = int(max(var_col.max(initial=0), 0)) + 1
    height = int(max(var_row.max(initial=0), 0)) + 1
    group = var_family.astype(np.int64) * (T + 1) + var_k            # (family, k)
    key = (group * height + var_row) * width + var_col               # sorted ascending by construction
    rows_out, cols_out, vals_out = [], [], []
    for fi, W in ((0, Q), (1, Q), (2, Ru), (3, Ru)):
        sel = np.flatnonzero(var_family == fi)
        if sel.size == 0 or sigma2[fi] == 0:
            continue
        Wc = sp.csc_array(W)
        pos, other_row, val = _csc_expand(Wc, var_row[sel])          # W[other_row, row] (W symmetric)
        want = (group[sel][pos] * height + other_row) * width + var_col[sel][pos]
        hit = np.searchsorted(key, want)
        hit = np.minimum(hit, n_vars - 1)
        ok = key[hit] == want
        rows_out.append(sel[pos][ok]), cols_out.append(hit[ok]), vals_out.append(sigma2[fi] * val[ok])
    if not rows_out:
        return sp.csr_array((n_vars, n_vars))
    H = sp.csr_array((np.concatenate(vals_out), (np.concatenate(rows_out), np.concatenate(cols_out))),
                     shape=(n_vars, n_vars))
    H.sum_duplicates()
    return H


def maps_from_vector(qp: QPData, z: np.ndarray, sup: OutputFeedbackSupports) -> dict:
    """{family: (X(0), ..., X(T))} (CSR, support entries only) read back from a solution `z` of `qp`
    (z stacks the entries in `assemble`'s order: family, k, row, col)."""
    out = {}
    start = 0
    for f in FAMILIES:
        elems = []
        for k in range(qp.T + 1):
            rows, cols = sup.entries[f][k]
            vals = z[start:start + rows.size]
            start += rows.size
            mat = sp.csr_array((vals, (rows, cols)), shape=sup.shapes[f])
            elems.append(mat)
        out[f] = tuple(elems)
    return out
