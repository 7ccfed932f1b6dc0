"""The equation of controller refinement: which entries of (Rc, Mc) are free, and the linear map
F v - g whose zero says that the controller (Rc, Mc) implements the target closed loop R, M
(R Phi = Rc, M Phi = Mc with Phi = (zI - A) Rc - B Mc; synthesis/refine.py minimizes around it)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.synthesis.maps import ClosedLoopMaps

__all__ = ["Unknowns", "free_entries", "phi_map", "block_toeplitz", "controller_equation", "compress_equation"]


@dataclass(frozen=True, eq=False)
class Unknowns:
    """The free entries of Rc(2..Tc) and Mc(1..Tc): block ('R' = 0 / 'M' = 1), k, row, column."""

    block: np.ndarray
    k: np.ndarray
    row: np.ndarray
    col: np.ndarray

    @property
    def size(self) -> int:
        return int(self.k.size)


def free_entries(maps: ClosedLoopMaps) -> Unknowns:
    parts = []
    for k in range(1, maps.horizon + 1):
        for block, mask in ((0, maps.support_R(k) if k >= 2 else None), (1, maps.support_M(k))):
            if mask is None:
                continue
            r, c = mask.nonzero()
            parts.append((np.full(r.size, block), np.full(r.size, k), r, c))
    cat = [np.concatenate([p[i] for p in parts]).astype(np.int64) for i in range(4)] if parts else \
        [np.zeros(0, dtype=np.int64)] * 4
    return Unknowns(*cat)


def phi_map(plant, unk: Unknowns, Tc: int):
    """Phi(k), k = 1..Tc+1, as P v + phi0 (vec column-major over (k, row) within each column j):
    Phi(k) = Rc(k) - A Rc(k-1) - B Mc(k-1), Rc(1) = I."""
    n = plant.n_states
    A, B = sp.csc_array(plant.A), sp.csc_array(plant.B)
    height = (Tc + 1) * n

    def at(k, r, j):      # position of Phi(k)[r, j]
        return j * height + (k - 1) * n + r

    rows, cols, vals = [], [], []
    ids = np.arange(unk.size)
    isR = unk.block == 0
    # + Rc(k) into Phi(k)
    rows.append(at(unk.k[isR], unk.row[isR], unk.col[isR]))
    cols.append(ids[isR])
    vals.append(np.ones(int(isR.sum())))
    # - A Rc(k) into Phi(k+1), - B Mc(k) into Phi(k+1)
    for mask, mat in ((isR, A), (~isR, B)):
        sub = sp.csc_array(mat[:, unk.row[mask]])
        coo = sub.tocoo()
        src = ids[mask][coo.col]
        rows.append(at(unk.k[src] + 1, coo.row, unk.col[src]))
        cols.append(src)
        vals.append(-coo.data)
    P = sp.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                     shape=(n * height, unk.size))
    phi0 = np.zeros(n * height)
    j = np.arange(n)
    phi0[at(1, j, j)] = 1.0                                   # Rc(1) = I
    Acoo = A.tocoo()
    np.add.at(phi0, at(2, Acoo.row, Acoo.col), -Acoo.data)    # - A Rc(1)
    return P, phi0


def block_toeplitz(blocks, Tc: int, n: int) -> sp.csr_array:
    """Rows i = 1..T+Tc, columns k = 1..Tc+1: block (i, k) = X(i - k + 1) for 1 <= i-k+1 <= T."""
    T = len(blocks) - 1
    rows = blocks[1].shape[0]
    grid = [[None] * (Tc + 1) for _ in range(T + Tc)]
    for k in range(1, Tc + 2):
        for a in range(1, T + 1):
            i = a + k - 1
            if i <= T + Tc:
                grid[i - 1][k - 1] = sp.csr_array(blocks[a])
    grid[0][0] = grid[0][0] if grid[0][0] is not None else sp.csr_array((rows, n))
    for i in range(T + Tc):
        if grid[i][Tc] is None:
            grid[i][Tc] = sp.csr_array((rows, n))
    return sp.csr_array(sp.block_array(grid, format="csr"))


def controller_equation(target: ClosedLoopMaps, unk: Unknowns, Tc: int):
    """(F, g) with F v - g the stacked residual [R * Phi - Rc; M * Phi - Mc] over steps 1..T+Tc, every
    column j (vec column-major): zero iff the controller implements the target maps exactly."""
    plant = target.plant
    n, m, T = plant.n_states, plant.n_inputs, target.horizon
    P, phi0 = phi_map(plant, unk, Tc)
    TR, TM = block_toeplitz(target.R, Tc, n), block_toeplitz(target.M, Tc, n)
    eye_n = sp.identity(n, format="csr")
    KR, KM = sp.kron(eye_n, TR, format="csr"), sp.kron(eye_n, TM, format="csr")
    hR, hM = (T + Tc) * n, (T + Tc) * m
    # selections of Rc(k) (k >= 2) and Mc(k) into the rows of step k
    ids = np.arange(unk.size)
    isR = unk.block == 0
    sel_R = sp.csr_array((np.ones(int(isR.sum())), (unk.col[isR] * hR + (unk.k[isR] - 1) * n + unk.row[isR], ids[isR])),
                         shape=(n * hR, unk.size))
    sel_M = sp.csr_array((np.ones(int((~isR).sum())),
                          (unk.col[~isR] * hM + (unk.k[~isR] - 1) * m + unk.row[~isR], ids[~isR])),
                         shape=(n * hM, unk.size))
    const_R = np.zeros(n * hR)
    j = np.arange(n)
    const_R[j * hR + j] = 1.0                                   # Rc(1) = I at step 1
    F = sp.vstack([KR @ P - sel_R, KM @ P - sel_M], format="csr")
    g = -np.concatenate([KR @ phi0 - const_R, KM @ phi0])
    return F, g


def compress_equation(F: sp.csr_array, g: np.ndarray, unk: Unknowns, n: int):
    """(Rf, c, r0) with ||F v - g||^2 = ||Rf v - c||^2 + r0^2. F is block diagonal by the column j that
    each unknown and each residual entry belong to, so one thin QR per column gives a triangular factor
    as wide as that column's unknowns (the program's cone shrinks from the residual's size to theirs)."""
    Fc = sp.csc_array(F)
    touched = np.zeros(g.size, dtype=bool)
    rest = 0.0
    rows_, cols_, vals_, c_ = [], [], [], []
    offset = 0
    for j in range(n):
        cols = np.flatnonzero(unk.col == j)
        if not cols.size:
            continue
        sub = Fc[:, cols]
        rows = np.unique(sub.tocoo().row)
        touched[rows] = True
        q, r = np.linalg.qr(sub[rows].toarray(), mode="reduced")
        cj = q.T @ g[rows]
        rest += float(g[rows] @ g[rows] - cj @ cj)
        rr, cc = np.nonzero(r)
        rows_.append(rr + offset)
        cols_.append(cols[cc])
        vals_.append(r[rr, cc])
        c_.append(cj)
        offset += r.shape[0]
    rest += float(g[~touched] @ g[~touched])
    if not rows_:
        return sp.csr_array((0, unk.size)), np.zeros(0), math.sqrt(rest)
    Rf = sp.csr_array((np.concatenate(vals_), (np.concatenate(rows_), np.concatenate(cols_))),
                      shape=(offset, unk.size))
    return Rf, np.concatenate(c_), math.sqrt(max(rest, 0.0))
