"""The implemented SLS loop (plant + compiled graph) as an LTI system read off the graph's gains, its
H2 cost and poles, and the cost and poles of many gain removals at once (low-rank updates).

The SLS realization delta = x - x_hat, x_hat = (z R - I) delta, u = z M delta with the *implemented*
gains R(k), M(k) (R(1) = I is structural) closes the loop as x = R psi, u = M psi,
psi = (I + Delta(z))^-1 w with I + Delta(z) = (zI - A) R(z) - B M(z) = I + sum_k D_k z^-k,
D_k = R(k+1) - A R(k) - B M(k) (R(T+1) = 0). Its poles are the eigenvalues of the block companion
of that polynomial (dimension n T; the graph's redundant copies of a delay line add only zero
eigenvalues). Removing gains that read the source states J changes Delta by a rank-|J| term
C(z) e_J^T, so the ablated maps follow from the intact ones by the Woodbury identity:

    X' = X - (dR_J + X C) S^-1 G_J,   U' = U - (dM_J + U C) S^-1 G_J,   S = I + G_J C,

with G = (I + Delta)^-1, X = R G, U = M G sampled on N points of the unit circle; the H2 cost is
(1/N) sum over those points of ||Q^1/2 X'||_F^2 + ||R_u^1/2 U'||_F^2 (Parseval: the sum of squared
impulse responses of the N-periodized response, i.e. over a horizon of N steps once it has decayed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import SignalGraph

__all__ = ["ImplementedLoop", "implemented_loop", "implemented_h2", "RemovalSet", "companion_radius", "simulated_h2",
           "COMPANION_LIMIT"]

# companion dimension n T up to which the poles are computed densely (exact); beyond it the new
# poles of each removal are the zeros of det S(z) and the intact ones come from Delta_T
COMPANION_LIMIT = 400
# up to this many states the frequency samples are computed with stacked dense products
DENSE_SPECTRA = 64


@dataclass(frozen=True, eq=False)
class RemovalSet:
    """Gains to remove, as arrays over the removed gains: matrix 0 = R (row = state) or 1 = M (row =
    actuator), spectral index k, row and source state col, and value."""

    matrix: np.ndarray
    k: np.ndarray
    row: np.ndarray
    col: np.ndarray
    value: np.ndarray

    @property
    def sources(self) -> np.ndarray:
        return unique(self.col)

    @property
    def size(self) -> int:
        return int(self.value.size)


@dataclass(frozen=True, eq=False)
class ImplementedLoop:
    """The gains of an SLS graph as dense spectral elements R (T+2, n, n; R[1] = I, R[T+1] = 0) and
    M (T+1, m, n), with the plant A, B and the cost weights' square roots."""

    A: np.ndarray
    B: np.ndarray
    R: np.ndarray
    M: np.ndarray
    Qh: np.ndarray
    Ruh: np.ndarray
    gains: RemovalSet          # every gain of the graph (block order), for selecting removals
    gain_block: np.ndarray     # graph block id of each gain

    @property
    def n(self) -> int:
        return int(self.A.shape[0])

    @property
    def m(self) -> int:
        return int(self.B.shape[1])

    @property
    def T(self) -> int:
        return int(self.M.shape[0] - 1)

    def D(self, R=None, M=None) -> np.ndarray:
        """D_k, k = 1..T, stacked (T, n, n): the coefficients of I + Delta(z) beyond the identity."""
        R = self.R if R is None else R
        M = self.M if M is None else M
        return R[2:] - self.A @ R[1:-1] - self.B @ M[1:]

    def defects(self, R=None, M=None) -> np.ndarray:
        """D as the health pass reads it (analysis/health.feasibility_defects): entries at the round-off of
        the terms forming them are zero, so a loop whose kept gains are feasible is structurally nilpotent
        (D = 0), never a dense companion of round-off whose eigenvalues show as |lambda| ~ 1e-16^(1/T)."""
        from mesocircuit.linalg.companion import feasibility_defects

        R = self.R if R is None else R
        M = self.M if M is None else M
        D = feasibility_defects(self.A, self.B, [sp.csr_array(r) for r in R[:-1]], [sp.csr_array(x) for x in M],
                                self.T)
        return np.stack([d.toarray() for d in D])

    def removed(self, rem: RemovalSet) -> tuple[np.ndarray, np.ndarray]:
        """R and M with the gains of `rem` taken out."""
        R, M = self.R.copy(), self.M.copy()
        r, m = rem.matrix == 0, rem.matrix == 1
        np.subtract.at(R, (rem.k[r], rem.row[r], rem.col[r]), rem.value[r])
        np.subtract.at(M, (rem.k[m], rem.row[m], rem.col[m]), rem.value[m])
        return R, M

    def intact_radius(self) -> tuple[float, str]:
        """Spectral radius of the intact implementation: the companion's (dense) for n T <= the limit,
        else rho(Delta_T)^(1/T), exact when D_1..D_(T-1) vanish (feasible maps, up to round-off)."""
        if self.n * self.T <= COMPANION_LIMIT:
            return companion_radius(self.defects()[None])[0], "companion eigenvalues (dense, exact)"
        delta_T = -self.defects()[-1]
        rho = float(np.abs(np.linalg.eigvals(delta_T)).max(initial=0.0))
        return rho ** (1.0 / self.T), "rho(Delta_T)^(1/T)"

    # ------------------------------------------------------------------ frequency domain

    def spectra(self, N: int) -> "_Spectra":
        """G = (I + Delta)^-1, the weighted closed loop Z = [Qh X; Ruh U] and the products the
        low-rank updates need, on the rfft grid of N points."""
        z = np.exp(2j * np.pi * np.arange(N // 2 + 1) / N)
        n, m = self.n, self.m
        if n <= DENSE_SPECTRA:
            return self._dense_spectra(N, z)
        # R(z), M(z) are as sparse as the supports: keep their union pattern, transform its values
        Rz = _sparse_spectrum(self.R[:-1], N)
        Mz = _sparse_spectrum(self.M, N)
        A, B = sp.csr_array(self.A), sp.csr_array(self.B)
        Qh, Ruh = sp.csr_array(self.Qh), sp.csr_array(self.Ruh)
        nw = z.size
        G = np.empty((nw, n, n), dtype=complex)
        GGH = np.empty((nw, n, n), dtype=complex)
        ZT = np.empty((n, nw, n + m), dtype=complex)
        ZGHT = np.empty((n, nw, n + m), dtype=complex)
        z_norm = np.empty(nw)
        for w in range(nw):
            Rw, Mw = Rz(w), Mz(w)
            L = (z[w] * Rw - A @ Rw - B @ Mw).toarray()
            G[w] = np.linalg.inv(L)
            GGH[w] = G[w] @ np.conj(G[w].T)
            # Z = [Qh R; Ruh M] G and Z G^H = [Qh R; Ruh M] (G G^H): sparse times dense
            Yw = sp.vstack([Qh @ Rw, Ruh @ Mw], format="csr")
            Zw = Yw @ G[w]
            ZT[:, w, :] = Zw.T
            ZGHT[:, w, :] = (Yw @ GGH[w]).T
            z_norm[w] = float(np.sum(Zw.real ** 2 + Zw.imag ** 2))
        return _Spectra(N=N, z=z, G=G, ZT=ZT, ZGHT=ZGHT, GGH=GGH, weight=_rfft_weights(N), z_norm=z_norm)

    def _dense_spectra(self, N: int, z: np.ndarray) -> "_Spectra":
        """The same quantities with stacked dense products (small n: no per-frequency Python loop)."""
        Rw = np.fft.rfft(self.R[:-1], n=N, axis=0)
        Mw = np.fft.rfft(self.M, n=N, axis=0)
        c = {name: getattr(self, name).astype(complex) for name in ("A", "B", "Qh", "Ruh")}
        G = np.linalg.inv(z[:, None, None] * Rw - c["A"] @ Rw - c["B"] @ Mw)
        Z = np.concatenate([c["Qh"] @ (Rw @ G), c["Ruh"] @ (Mw @ G)], axis=1)
        GH = np.conj(np.swapaxes(G, 1, 2))
        return _Spectra(N=N, z=z, G=G, ZT=np.ascontiguousarray(np.moveaxis(Z, 2, 0)),
                        ZGHT=np.ascontiguousarray(np.moveaxis(Z @ GH, 2, 0)), GGH=G @ GH,
                        weight=_rfft_weights(N), z_norm=np.sum(np.abs(Z) ** 2, axis=(1, 2)))

    def intact_h2(self, spec: "_Spectra", every: int = 1) -> float:
        sel = slice(None, None, every)
        return float(np.sum(spec.weight_for(every) * spec.z_norm[sel]))

    def removal_h2(self, spec: "_Spectra", removals: list[RemovalSet], chunk: int = 64,
                   ) -> tuple[np.ndarray, np.ndarray, list]:
        """H2 of the loop after each removal on grid N and on the grid N/2 (every second point, for the
        convergence check), and the time coefficients of det S(z)'s matrix S (for its zeros)."""
        fine = np.full(len(removals), np.nan)
        coarse = np.full(len(removals), np.nan)
        s_coeff: list = [None] * len(removals)
        groups: dict[int, list[int]] = {}
        for i, rem in enumerate(removals):
            groups.setdefault(int(rem.sources.size), []).append(i)
        for r, members in groups.items():
            for start in range(0, len(members), chunk):
                idx = members[start:start + chunk]
                if r == 0:
                    fine[idx] = self.intact_h2(spec)
                    coarse[idx] = self.intact_h2(spec, every=2)
                    continue
                f, c, s = self._chunk(spec, [removals[i] for i in idx], r)
                fine[idx], coarse[idx] = f, c
                for i, coeff in zip(idx, s):
                    s_coeff[i] = coeff
        return fine, coarse, s_coeff

    def _chunk(self, spec: "_Spectra", rems: list[RemovalSet], r: int):
        n, m, b = self.n, self.m, len(rems)
        A_csc = sp.csc_array(self.A)
        B_csc = sp.csc_array(self.B)
        J = np.stack([rem.sources for rem in rems])                          # (b, r)
        rows = [self._c_rows(rem, A_csc, B_csc) for rem in rems]
        rc = max(len(x) for x in rows)
        rows_pad = np.stack([np.r_[x, np.full(rc - len(x), x[0])] for x in rows])   # (b, rc)
        nw = spec.z.size
        zinv = spec.z ** -1
        C = np.zeros((b, nw, rc, r), dtype=complex)                        # C restricted to its rows
        num = np.zeros((b, nw, n + m, r), dtype=complex)                   # [Qh dR_J; Ruh dM_J] + Z C
        for a, rem in enumerate(rems):
            col = np.searchsorted(J[a], rem.col)
            phase = zinv[:, None] ** rem.k[None, :]                        # (nw, gains)
            isr = rem.matrix == 0
            r_rows, r_at = np.unique(rem.row[isr], return_inverse=True)
            m_rows, m_at = np.unique(rem.row[~isr], return_inverse=True)
            # dR_J, dM_J on their nonzero rows only: (nw, rows, r)
            dR = _scatter(phase[:, isr] * rem.value[isr], r_at, col[isr], r_rows.size, r)
            dM = _scatter(phase[:, ~isr] * rem.value[~isr], m_at, col[~isr], m_rows.size, r)
            at = rows[a]
            on_r = np.searchsorted(at, r_rows)
            block = self.A[np.ix_(at, r_rows)] @ dR + self.B[np.ix_(at, m_rows)] @ dM
            block[:, on_r] -= spec.z[:, None, None] * dR
            C[a, :, :at.size] = block
            num[a] = np.concatenate([self.Qh[:, r_rows] @ dR, self.Ruh[:, m_rows] @ dM], axis=1)
        for a in range(b):
            num[a] += np.moveaxis(spec.ZT[rows_pad[a]], 0, 2) @ C[a]       # (nw, n+m, rc) @ (nw, rc, r)
        GJ = np.moveaxis(spec.G[:, J[:, :, None], rows_pad[:, None, :]], 1, 0)   # (b, nw, r, rc)
        S = np.eye(r) + GJ @ C                                              # (b, nw, r, r)
        F = np.swapaxes(np.linalg.solve(np.swapaxes(S, 2, 3), np.swapaxes(num, 2, 3)), 2, 3)
        PJ = np.moveaxis(spec.ZGHT[J], 1, 3)                                # (b, nw, n+m, r)
        GG = np.moveaxis(spec.GGH[:, J[:, :, None], J[:, None, :]], 1, 0)   # (b, nw, r, r)
        FHF = np.conj(np.swapaxes(F, 2, 3)) @ F
        per_w = (spec.z_norm[None, :] - 2 * np.real(np.sum(np.conj(F) * PJ, axis=(2, 3)))
                 + np.real(np.sum(FHF * np.swapaxes(GG, 2, 3), axis=(2, 3))))   # (b, nw)
        fine = per_w @ spec.weight_for(1)
        coarse = per_w[:, ::2] @ spec.weight_for(2)
        s_time = np.fft.irfft(S, n=spec.N, axis=1)                          # (b, N, r, r)
        return fine, coarse, list(s_time)

    def _c_rows(self, rem: RemovalSet, A_csc, B_csc) -> np.ndarray:
        """Rows where C = -(zI - A) dR_J + B dM_J can be nonzero."""
        r_rows = unique(rem.row[rem.matrix == 0])
        m_cols = unique(rem.row[rem.matrix == 1])
        parts = [r_rows]
        if r_rows.size:
            parts.append(A_csc[:, r_rows].tocoo().row)
        if m_cols.size:
            parts.append(B_csc[:, m_cols].tocoo().row)
        rows = unique(np.concatenate(parts).astype(np.int64))
        return rows if rows.size else np.zeros(1, dtype=np.int64)


@dataclass(frozen=True, eq=False)
class _Spectra:
    N: int
    z: np.ndarray
    G: np.ndarray
    ZT: np.ndarray       # (n, nw, n+m): column j of Z at every frequency
    ZGHT: np.ndarray     # (n, nw, n+m): column j of Z G^H
    GGH: np.ndarray
    weight: np.ndarray
    z_norm: np.ndarray

    def weight_for(self, every: int) -> np.ndarray:
        return self.weight if every == 1 else _rfft_weights(self.N // every)


def _sparse_spectrum(stack: np.ndarray, N: int):
    """w -> the CSR matrix sum_k stack[k] z_w^-k on the rfft grid of N points (union pattern)."""
    rows, cols = np.nonzero(np.any(stack != 0, axis=0))
    values = np.fft.rfft(stack[:, rows, cols], n=N, axis=0)
    shape = stack.shape[1:]
    return lambda w: sp.csr_array((values[w], (rows, cols)), shape=shape)


def _scatter(vals: np.ndarray, row: np.ndarray, col: np.ndarray, n_rows: int, r: int) -> np.ndarray:
    """Sum (nw, gains) values into a dense (nw, n_rows, r) array at (row, col) per gain."""
    size = n_rows * r
    if size == 0:
        return np.zeros((vals.shape[0], n_rows, r), dtype=complex)
    onehot = sp.csr_array((np.ones(row.size), (row * r + col, np.arange(row.size))), shape=(size, row.size))
    return np.asarray(onehot @ vals.T).T.reshape(vals.shape[0], n_rows, r)


def _rfft_weights(N: int) -> np.ndarray:
    """Parseval weights of the rfft grid: sum over the full circle / N."""
    w = np.full(N // 2 + 1, 2.0)
    w[0] = 1.0
    if N % 2 == 0:
        w[-1] = 1.0
    return w / N


def implemented_loop(graph: SignalGraph, maps=None) -> ImplementedLoop:
    """Read the implemented R(k), M(k) off an SLS graph's gain blocks (dense: n up to a few hundred
    states times T). `maps` (the ClosedLoopMaps beside the graph) gives the cost weights Q, R_u; without
    them the library's defaults (Q = I, R_u = 1e-6 I) are used."""
    from mesocircuit.realizations import realization_of_graph

    real = realization_of_graph(graph, "the ablation experiments")
    if not real.psi_form:
        raise InputError(f"the ablation experiments need an SLS controller whose loop closes through R and M "
                         f"(method sls, realization patch, wires or broadcast); this graph is "
                         f"{real.method.value} ({real.name.value}), which has no internal feedback pathways "
                         f"of that form to remove")
    if not graph.plant.has_matrices or graph.plant.state_node is None or graph.plant.actuator_node is None:
        raise InputError("the graph carries no plant matrices or node maps (plant.A, plant.B, state_node, "
                         "actuator_node); compile it from maps, or read a graph JSON that has them")
    n, m = graph.n_states, graph.n_inputs
    gains = real.read_gains(graph)
    T = int(graph.provenance.horizon if graph.provenance.horizon is not None else gains.k.max(initial=1))
    if n * n * (T + 2) * 8 > 2**30:
        raise InputError(f"the ablation works on dense spectral elements, (T+2) n^2 = {(T + 2) * n * n:,} doubles "
                         f"here (n = {n} states, T = {T}); use a smaller instance (--nodes) for the experiment")
    rs = RemovalSet(matrix=gains.matrix, k=gains.k, row=gains.row, col=gains.col, value=gains.value)
    gain_blocks = _gain_blocks(graph, real)
    R = np.zeros((T + 2, n, n))
    M = np.zeros((T + 1, m, n))
    R[1] = np.eye(n)
    isr = rs.matrix == 0
    np.add.at(R, (rs.k[isr], rs.row[isr], rs.col[isr]), rs.value[isr])
    np.add.at(M, (rs.k[~isr], rs.row[~isr], rs.col[~isr]), rs.value[~isr])
    A = np.asarray(sp.csr_array(graph.plant.A).toarray(), dtype=float)
    B = np.asarray(sp.csr_array(graph.plant.B).toarray(), dtype=float)
    Qh, Ruh = _weight_roots(maps, n, m)
    return ImplementedLoop(A=A, B=B, R=R, M=M, Qh=Qh, Ruh=Ruh, gains=rs, gain_block=gain_blocks)


def _gain_blocks(graph: SignalGraph, real) -> np.ndarray:
    """Graph block id of each gain the realization reads back (the read-back is in block order)."""
    from mesocircuit.realizations.base import gain_blocks

    return gain_blocks(graph, real.gain_roles)


def _weight_roots(maps, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    if maps is None:
        return np.eye(n), np.sqrt(1e-6) * np.eye(m)
    from mesocircuit.synthesis.weights import weight_matrices

    Q, Ru = weight_matrices(maps.plant, maps.problem)
    return _psd_root(Q.toarray()), _psd_root(Ru.toarray())


def _psd_root(W: np.ndarray) -> np.ndarray:
    if np.count_nonzero(W - np.diag(np.diag(W))) == 0:
        return np.diag(np.sqrt(np.maximum(np.diag(W), 0.0)))
    lam, V = np.linalg.eigh(W)
    return (V * np.sqrt(np.maximum(lam, 0.0))) @ V.T


def companion_radius(D: np.ndarray) -> np.ndarray:
    """Spectral radius of psi(t) = -sum_k D_k psi(t-k) for a stack of systems D (b, T, n, n): the
    largest |eigenvalue| of each block companion matrix (dense); exactly 0, without eigenvalues, for a
    system whose D_k all vanish (nilpotent by structure)."""
    b, T, n, _ = D.shape
    zero = ~np.any(D != 0, axis=(1, 2, 3))
    if zero.all():
        return np.zeros(b)
    if zero.any():
        out = np.zeros(b)
        out[~zero] = companion_radius(D[~zero])
        return out
    comp = np.zeros((b, n * T, n * T))
    comp[:, :n, :] = -np.concatenate(list(np.moveaxis(D, 1, 0)), axis=2)
    if T > 1:
        comp[:, n:, :-n] = np.eye(n * (T - 1))
    from mesocircuit.core.threads import one_blas_thread

    with one_blas_thread():   # the same bits whatever thread pool the caller set up
        return np.abs(np.linalg.eigvals(comp)).max(axis=1)


def sparse_companion_radius(D: np.ndarray) -> float:
    """Spectral radius of one system psi(t) = -sum_k D_k psi(t-k) (D: (T, n, n)) by ARPACK on the
    sparse block companion (for removals too wide for the low-rank zeros)."""
    from scipy.sparse.linalg import ArpackNoConvergence, eigs

    T, n, _ = D.shape
    top = sp.csr_array(-np.concatenate(list(D), axis=1))
    top.eliminate_zeros()
    shift = sp.hstack([sp.identity(n * (T - 1), format="csr"), sp.csr_array((n * (T - 1), n))], format="csr")
    comp = sp.vstack([top, shift], format="csr") if T > 1 else top
    try:
        vals = eigs(comp, k=6, which="LM", return_eigenvectors=False, ncv=min(comp.shape[0] - 1, 60),
                    maxiter=20000, tol=1e-10)
    except ArpackNoConvergence as exc:
        vals = exc.eigenvalues
    return float(np.abs(vals).max()) if len(vals) else float("nan")


def zeros_radius(s_time: np.ndarray, floor: float = 1e-13, limit: int = 400) -> float | None:
    """Largest |zero| of det S(z), S(z) = sum_t s_t z^-t (s_0 = I), from its time coefficients
    (N, r, r): the block companion of the polynomial truncated where the coefficients fall below
    `floor` of the largest; None when that companion would exceed `limit`."""
    mags = np.abs(s_time).max(axis=(1, 2))
    keep = np.flatnonzero(mags > floor * mags.max())
    L = int(keep.max()) if keep.size else 0
    if L == 0:
        return 0.0
    r = s_time.shape[1]
    if r * L > limit:
        return None         # a slowly decaying S: the caller uses the ablated loop's companion instead
    comp = np.zeros((r * L, r * L))
    s0inv = np.linalg.inv(s_time[0])
    comp[:r, :] = -np.concatenate([s0inv @ s_time[t] for t in range(1, L + 1)], axis=1)
    if L > 1:
        comp[r:, :-r] = np.eye(r * (L - 1))
    return float(np.abs(np.linalg.eigvals(comp)).max())


def implemented_h2(graph: SignalGraph, maps=None, max_horizon: int = 16384, tol: float = 1e-10) -> float | None:
    """H2 cost of the implemented loop (None when it is not internally stable): the frequency-domain
    sum over N points, N doubled until the N/2 result agrees to `tol`."""
    from mesocircuit.core.threads import one_blas_thread

    loop = implemented_loop(graph, maps)
    with one_blas_thread():
        if loop.intact_radius()[0] >= 1 - 1e-9:
            return None
        N = int(max(64, 2 ** int(np.ceil(np.log2(4 * (loop.T + 1))))))
        while True:
            spec = loop.spectra(N)
            fine, coarse = loop.intact_h2(spec), loop.intact_h2(spec, every=2)
            if abs(fine - coarse) <= tol * abs(fine) or 2 * N > max_horizon:
                return fine
            N *= 2


def simulated_h2(graph: SignalGraph, steps: int, maps=None) -> float:
    """H2 cost of graph + plant by direct simulation on the vectorized executor: a unit impulse on
    every state, `steps` steps, sum of ||Q^1/2 x||^2 + ||R_u^1/2 u||^2 (the cross-check of the
    frequency-domain costs)."""
    from mesocircuit.graph.execute import simulate_batch

    n, m = graph.n_states, graph.n_inputs
    w = np.zeros((n, steps, n))
    w[np.arange(n), 0, np.arange(n)] = 1.0
    tr = simulate_batch(graph, w)
    Qh, Ruh = _weight_roots(maps, n, m)
    x = np.concatenate([tr.x, tr.x_final[:, None, :]], axis=1)
    return float(np.sum((x @ Qh.T) ** 2) + np.sum((tr.u @ Ruh.T) ** 2))
