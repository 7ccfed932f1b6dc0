"""The loop psi = (I + sum_k D_k z^-k)^-1 w of an SLS design's kept gains, and the radius of any such loop.

With the kept gains R~, M~ (R~(1) = I structural) the loop is psi = (I + sum_k D_k z^-k)^-1 w with
D_k = R~(k+1) - A R~(k) - B M~(k), k = 1..T (R~(T+1) = 0, so D_T = -(A R~(T) + B M~(T)) = -Delta_T)
(`feasibility_defects`); its poles are the roots of det(z^T I + sum_k D_k z^(T-k)). `companion_radius_of`
finds their radius from the sparse block companion over psi's history, built only from the nonzero D_k:
column j keeps psi_j back to its largest lag read, and each strongly connected block with period p (every
cycle a multiple of p steps: p = T for the Delta_T-only case) is reduced exactly to the p-th power on one
cyclic class, rho = rho(class block)^(1/p). Entries of D_k at the round-off of the terms forming them count
as zero (they are the design's own floating-point feasibility).

Large loops of shift-invariant plants (the ring and torus families, actuated every g-th node): when the
D_k are block-circulant under the plant's node translation, checked on the D_k themselves, the radius is
exact through one small dense companion per Fourier mode (linalg/fourier_modes.py); when they break the
symmetry the note says so and the bracket of linalg/spectral.py is reported.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.linalg.fourier_modes import modal_companion_radius
from mesocircuit.linalg.spectral import SpectralRadius, periodic_radius, spectral_radius_of

__all__ = ["companion_radius_of", "feasibility_defects", "COMPANION_DENSE_LIMIT", "FOURIER_MODES",
           "ROUNDOFF_UNITS"]

# a block companion's dense eigenvalues up to this size (about 1 s on one thread at 1500): its bracket
# is loose (the shift's unit entries), and a small output-feedback loop's companion is already 410
COMPANION_DENSE_LIMIT = 1500
# solve large block-circulant loops through their Fourier modes (linalg/fourier_modes.py); off only to test
# the bracket that non-symmetric loops get
FOURIER_MODES = True
# an entry of D_k within this many unit round-offs of the terms forming it (|R(k+1)| + |A| |R(k)| +
# |B| |M(k)|, per entry, times the number of products summed) is floating-point zero
ROUNDOFF_UNITS = 4.0


def feasibility_defects(A, B, R: list, M: list, T: int) -> list:
    """D_k = R(k+1) - A R(k) - B M(k) for k = 1..T (R(1) = I is structural, R(T+1) = 0), sparse: the
    coefficients of I + Delta(z) = (zI - A) R(z) - B M(z) beyond the identity. R, M: CSR spectral
    elements k = 0..T. Entries at the round-off of their column are removed: |D_k[i, j]| <= u S_j with
    S_j the largest term |R(k+1)|, |A| |R(k)|, |B| |M(k)| of column j over every k (the solver works
    column by column, and the executed graph rounds at that scale too), u = ROUNDOFF_UNITS times the
    products summed per entry times the unit round-off."""
    n = A.shape[0]
    A, B = sp.csr_array(A), sp.csr_array(B)
    absA, absB = abs(A), abs(B)
    terms = 1 + int(np.diff(A.indptr).max(initial=0)) + int(np.diff(B.indptr).max(initial=0))
    unit = np.finfo(float).eps * ROUNDOFF_UNITS * terms
    eye = sp.identity(n, format="csr")
    raw, col_scale = [], np.zeros(n)
    for k in range(1, T + 1):
        Rk = eye if k == 1 else R[k]
        nxt = R[k + 1] if k < T else sp.csr_array((n, n))
        raw.append(sp.csr_array(nxt - A @ Rk - B @ M[k]))
        for term in (abs(nxt), absA @ abs(Rk), absB @ abs(M[k])):
            term = sp.coo_array(term)
            np.maximum.at(col_scale, term.col, term.data)
    out = []
    for D in raw:
        D = sp.csr_array(D)
        D.sum_duplicates()
        cols = D.indices
        small = np.abs(D.data) <= unit * col_scale[cols]
        if small.any():
            D.data[small] = 0.0
            D.eliminate_zeros()
        out.append(D)
    return out


def companion_radius_of(D: list, scale: float | None = None, plant=None, owner=None) -> SpectralRadius:
    """Spectral radius of psi(t) = -sum_k D_k psi(t - k) (D = [D_1 .. D_T], sparse n x n): the roots of
    det(z^T I + sum_k D_k z^(T-k)), from the sparse block companion over psi's history built from the
    nonzero D_k only. The lags present share g = gcd(k): the polynomial is one in zeta = z^g, whose
    companion is smaller by g and whose radius is rho^g. Column j keeps psi_j back to its own largest
    lag L_j; strongly connected blocks are reduced exactly by their period (`periodic_radius`).

    Above DENSE_LIMIT cells the bracket works on the similar matrix S^-1 C S, S = diag(alpha^-l) over
    the cells' lags l (the same eigenvalues): its shift entries are alpha and its D_k entries
    D_k alpha^(1-k), so with alpha near the radius (`scale`, default rho(D_T)^(1/T)) the norms in
    Gelfand's bound no longer carry the shift's 1 and the bracket closes around the radius.

    With `plant` (its node maps, A and B; `owner[i]` the node of psi's index i, default the plant's
    state_node), a companion above COMPANION_DENSE_LIMIT cells is first solved exactly through the Fourier
    modes of the plant's node translation when the D_k are block-circulant under it (linalg/fourier_modes.py,
    which checks that on the D_k themselves); the note says why when it does not apply."""
    present = [k for k, d in enumerate(D, start=1) if d.nnz]
    if not present:
        return SpectralRadius(0.0, 0.0, 0.0, True, "exact: every D_k = 0, every pole at 0")
    g = int(np.gcd.reduce(present))
    n = D[0].shape[0]
    coo = [(k // g, sp.coo_array(D[k - 1])) for k in present]
    L = np.zeros(n, dtype=np.int64)
    for lag, c in coo:
        np.maximum.at(L, c.col, lag)
    offset = np.r_[0, np.cumsum(L)[:-1]]
    N = int(L.sum())
    rows, cols, vals = [], [], []
    stored = L >= 1
    for lag, c in coo:
        keep = stored[c.row]            # psi_i that nothing reads back has no dynamics of its own
        rows.append(offset[c.row[keep]])
        cols.append(offset[c.col[keep]] + lag - 1)
        vals.append(-c.data[keep])
    chain = np.flatnonzero(np.repeat(L, L) >= 1)
    cell_lag = np.arange(N) - np.repeat(offset, L) + 1
    shift = chain[cell_lag[chain] >= 2]
    rows.append(shift)
    cols.append(shift - 1)
    vals.append(np.ones(shift.size))
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    head = f"companion of psi's history ({N} cells from {len(present)} nonzero D_k)"
    refused = ""
    if N > COMPANION_DENSE_LIMIT and plant is not None and FOURIER_MODES:
        modal = modal_companion_radius(D, plant, owner)
        if modal.radius is not None:
            return SpectralRadius(modal.radius, modal.radius, modal.radius, True, f"{head}, {modal.note}")
        refused = f"; {modal.reason}"
    comp = sp.csr_array((vals, (rows, cols)), shape=(N, N))
    r = periodic_radius(comp, dense_limit=COMPANION_DENSE_LIMIT)
    note = f"{head}, {r.note}"
    if N > COMPANION_DENSE_LIMIT and not r.exact:
        r, note = _scaled_bracket(r, D, present, g, L, offset, cell_lag, rows, cols, vals, N, len(present), scale)
    if g > 1:
        r = r.root(g)
        note = f"lags share the factor {g}: rho(companion in z^{g})^(1/{g}); " + note
    return SpectralRadius(r.value, r.lower, r.upper, r.exact, note + refused)


def _scaled_bracket(r, D, present, g, L, offset, cell_lag, rows, cols, vals, N, count, scale):
    """The bracket of a large companion tightened by a diagonal similarity S = diag(alpha^-lag): the
    shift entries become alpha, the D_k entries D_k alpha^(1-k). alpha minimizes the one-step bound
    max(alpha, max_i sum_k ||D_k[i, :]||_1 alpha^(1-k)) over a grid from rho(D_T)^(1/T) to 1; the
    value reported is rho(D_T)^(1/T) (the radius without the other D_k) when it lies in the bracket."""
    last = max(present)
    rho0 = spectral_radius_of(D[last - 1]).value ** (g / last) if scale is None else float(scale)
    lags = np.array([k // g for k in present], dtype=np.int64)
    n = D[0].shape[0]
    row_norm = np.stack([np.asarray(abs(D[k - 1]).sum(axis=1)).ravel() for k in present], axis=1)  # (n, K)
    grid = np.geomspace(max(rho0, 1e-6), max(1.0, rho0) * 1.0001, 48)
    bound = np.maximum(grid, (row_norm @ (grid[None, :] ** (1 - lags[:, None]))).max(axis=0))
    alpha = float(grid[int(np.argmin(bound))])
    weighted = sp.csr_array((vals * alpha ** (cell_lag[rows] - cell_lag[cols]).astype(float), (rows, cols)),
                            shape=(N, N))
    scaled = periodic_radius(weighted)
    head = f"companion of psi's history ({N} cells from {count} nonzero D_k)"
    if scaled.upper >= r.upper:
        return r, f"{head}, {r.note}"
    lower = max(r.lower, scaled.lower)
    upper = scaled.upper
    value = min(max(rho0, lower), upper) if not scaled.exact else scaled.value
    how = "value rho(D_T)^(1/T), inside the bracket" if not scaled.exact else "exact"
    return (SpectralRadius(value, lower, upper, scaled.exact, scaled.note),
            f"{head}, similarity-scaled by alpha = {alpha:.4g} per lag ({how}), {scaled.note}")

