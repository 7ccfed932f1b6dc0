"""Health of the implemented SLS loop, part by part: psi(t) = -sum_k D_k psi(t - k) with D_k = R(k+1) -
A R(k) - B M(k) of the kept gains (linalg/companion.py's feasibility_defects), whose column j each part
computes for its own states from its halo (column j reaches rows within reach + 1 of j, inside H2).

Two ways to its spectral radius, neither holding D in one process:

  exact    on a plant invariant under a node translation (linalg/symmetry.py's lattice): each part
           reduces its columns to the group's cell offsets (sum, count, max, min per entry of the
           symbol); the client checks the D_k are block-circulant to SYMMETRY_TOL of their scale and
           solves one small companion per Fourier mode (conjugates share a radius): the radius of
           the group average, which equals every D_k to that tolerance; the dominant mode's eigenpair,
           lifted to every cell, must solve the compiled D_k (the parts' columns, applied where they
           are) to RESIDUAL_TOL, as the whole-graph path requires.
  bound    otherwise: the Collatz-Wielandt bound of the nonnegative companion |C| (entries |D_k|, the
           shift's ones) over psi's history, rho(C) <= rho(|C|) <= max_i (|C| x)_i / x_i for any x > 0,
           with x[j, l] = v_j rho^-(l-1): the parts assemble P(rho) = sum_k rho^-k |D_k| from their
           columns (one sparse matrix of one D_k's size, never the D_k themselves), the client finds
           rho where rho(P(rho)) = 1 and v > 0 from (I - P(rho)) v = 1, and computes the ratio. A
           rigorous upper bound on the radius (rounding of the sums allowed for), tight when the loop's
           signs do not cancel; no lower bound is claimed (0)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.linalg.fourier_modes import RESIDUAL_TOL

__all__ = ["PartLoop", "PartitionedHealth", "part_loop", "part_rows", "part_matrix", "part_symbol", "part_residual",
           "partitioned_health", "symmetry_context"]

_ROUNDING = 1e-12        # the bound's allowance for rounding in the sums


@dataclass(frozen=True, eq=False)
class PartLoop:
    """Part p's columns of the D_k: `states` (its own, global ids), `rows` (the global states they
    reach), `D[k - 1]` (len(rows) x len(states), CSR) for k = 1..T."""

    states: np.ndarray
    rows: np.ndarray
    D: tuple


@dataclass(frozen=True)
class PartitionedHealth:
    """rho of the implemented loop: `value`, `lower` <= rho <= `upper`, `exact`, and the `note` saying how."""

    value: float | None
    lower: float
    upper: float
    exact: bool
    note: str

    @property
    def stable(self) -> bool | None:
        if self.value is None:
            return None
        return True if self.upper < 1.0 else (False if self.lower >= 1.0 else None)

    def text(self) -> str:
        if self.value is None:
            return self.note
        if self.exact:
            verdict = "stable" if self.value < 1 else "NOT stable"
            return f"spectral radius {self.value:.6f} ({verdict}; {self.note})"
        verdict = "stable" if self.upper < 1 else "undecided"
        return f"spectral radius <= {self.upper:.6f} ({verdict}; {self.note})"


def part_loop(shared, local, max_gain: float) -> PartLoop:
    """Part p's columns of the D_k from its halo maps and the whole graph's gain tolerance."""
    from mesocircuit.linalg.companion import feasibility_defects
    from mesocircuit.core.methods import Method
    from mesocircuit.realizations.base import realization_for

    maps = local.maps
    real = realization_for(Method(maps.method), shared.realization)
    gains = real.candidate_gains(maps)
    keep = np.abs(gains.value) > shared.tol * max_gain if max_gain > 0 else np.zeros(gains.size, dtype=bool)
    kept = gains.subset(keep)
    plant = maps.plant
    n, m, T = plant.n_states, plant.n_inputs, int(maps.problem.T)
    R = kept.elements(0, T + 1, n, n)
    M = kept.elements(1, T + 1, m, n)
    D = [sp.csr_array(d[:, local.owned_states_local]) for d in feasibility_defects(plant.A, plant.B, R, M, T)]
    rows = np.unique(np.concatenate([sp.coo_array(d).row for d in D] + [np.zeros(0, np.int64)]))
    D = tuple(sp.csr_array(d[rows]) for d in D)
    return PartLoop(states=local.states[local.owned_states_local], rows=local.states[rows], D=D)


def part_rows(loop: PartLoop) -> np.ndarray:
    """The global states the part's columns reach."""
    return loop.rows


def part_matrix(loop: PartLoop, rho: float) -> tuple:
    """The part's columns of P(rho) = sum_k rho^-k |D_k| as global (rows, cols, values)."""
    acc = None
    for k, d in enumerate(loop.D, start=1):
        if d.nnz:
            term = abs(d) * rho ** -k
            acc = term if acc is None else acc + term
    if acc is None:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    c = sp.coo_array(acc)
    return loop.rows[c.row], loop.states[c.col], c.data


def part_residual(loop: PartLoop, x_own: np.ndarray, lam: complex, K: int) -> tuple:
    """The part's share of P(lambda) x = lambda^K x + sum_k lambda^(K-k) D_k x (its columns, on its rows),
    with per k its largest column sum of |D_k| and its row sums of |D_k| (for the norm bound)."""
    out = np.zeros(loop.rows.size, dtype=complex)
    col_max, row_sums = [], []
    for k, d in enumerate(loop.D, start=1):
        a = abs(d)
        out += lam ** (K - k) * (d @ x_own) if d.nnz else 0.0
        col_max.append(float(a.sum(axis=0).max(initial=0.0)))
        row_sums.append(np.asarray(a.sum(axis=1)).ravel())
    return out, np.array(col_max), np.stack(row_sums) if row_sums else np.zeros((0, loop.rows.size))


def symmetry_context(plant):
    """(lattice, cell_of, slot_of, width) of the plant's node translation for the loop's states, or
    (None, reason)."""
    from mesocircuit.linalg.fourier_modes import index_cells
    from mesocircuit.linalg.symmetry import node_symmetry

    n, m = plant.n_states, plant.n_inputs
    lattice = node_symmetry(plant, sp.identity(n, format="csr"), sp.identity(m, format="csr"))
    if lattice is None:
        return None, "the plant (A, B) is not invariant under a node translation"
    cells = index_cells(plant.state_node, lattice)
    if cells is None:
        return None, "the loop's states are not spread evenly over the cells"
    n_cells, width = cells.shape
    cell_of = np.empty(cells.size, dtype=np.int64)
    slot_of = np.empty(cells.size, dtype=np.int64)
    cell_of[cells.ravel()] = np.repeat(np.arange(n_cells), width)
    slot_of[cells.ravel()] = np.tile(np.arange(width), n_cells)
    return (lattice, cell_of, slot_of, width), ""


def part_symbol(loop: PartLoop, context) -> tuple:
    """The part's share of the group average: per symbol entry key ((k * cells + offset) * width + row
    slot) * width + column slot, the sum, count, max and min of its columns' entries."""
    lattice, cell_of, slot_of, width = context
    L1, L2 = lattice.periods
    n_cells = L1 * L2
    keys, vals = [np.zeros(0, np.int64)], [np.zeros(0)]
    for k, d in enumerate(loop.D, start=1):
        c = sp.coo_array(d)
        c.sum_duplicates()
        row, col = loop.rows[c.row], loop.states[c.col]
        a1, a2 = np.divmod(cell_of[row], L2)
        b1, b2 = np.divmod(cell_of[col], L2)
        off = ((b1 - a1) % L1) * L2 + (b2 - a2) % L2
        keys.append(((k * n_cells + off) * width + slot_of[row]) * width + slot_of[col])
        vals.append(c.data)
    keys, vals = np.concatenate(keys), np.concatenate(vals)
    uniq, inv = np.unique(keys, return_inverse=True)
    total = np.bincount(inv, weights=vals, minlength=uniq.size)
    count = np.bincount(inv, minlength=uniq.size)
    hi = np.full(uniq.size, -np.inf)
    lo = np.full(uniq.size, np.inf)
    np.maximum.at(hi, inv, vals)
    np.minimum.at(lo, inv, vals)
    scale = float(np.abs(vals).max(initial=0.0))
    return uniq, total, count, hi, lo, scale


def _modal(shares, context, T: int) -> PartitionedHealth | str:
    """The exact radius from the parts' symbol shares, or the reason the Fourier path does not apply."""
    from mesocircuit.core.threads import one_blas_thread
    from mesocircuit.linalg.fourier_modes import SYMMETRY_TOL

    lattice, _, _, width = context
    L1, L2 = lattice.periods
    n_cells = L1 * L2
    keys = np.concatenate([s[0] for s in shares])
    uniq, inv = np.unique(keys, return_inverse=True)
    total = np.bincount(inv, weights=np.concatenate([s[1] for s in shares]), minlength=uniq.size)
    count = np.bincount(inv, weights=np.concatenate([s[2] for s in shares]), minlength=uniq.size)
    hi = np.full(uniq.size, -np.inf)
    lo = np.full(uniq.size, np.inf)
    np.maximum.at(hi, inv, np.concatenate([s[3] for s in shares]))
    np.minimum.at(lo, inv, np.concatenate([s[4] for s in shares]))
    scale = max(s[5] for s in shares)
    if uniq.size == 0 or scale == 0:
        return PartitionedHealth(0.0, 0.0, 0.0, True, "exact: every D_k = 0, every pole at 0")
    mean = total / n_cells
    dev = float(np.maximum(hi - mean, mean - lo).max())
    partial = count < n_cells
    if np.any(partial):
        dev = max(dev, float(np.abs(mean[partial]).max()))
    asym = dev / scale
    if asym > SYMMETRY_TOL:
        return (f"the kept gains break the {lattice.describe()} (the D_k differ from their block-circulant "
                f"average by {asym:.2g} of their scale, above {SYMMETRY_TOL:g})")
    rest, col = np.divmod(uniq, width)
    rest, row = np.divmod(rest, width)
    lag, off = np.divmod(rest, n_cells)
    size = width * T
    l1, l2 = np.divmod(np.arange(n_cells), L2)
    mirror = ((-l1) % L1) * L2 + (-l2) % L2
    modes = np.flatnonzero(np.arange(n_cells) <= mirror)
    d1, d2 = np.divmod(off, L2)
    # companion of z^T I + sum_k Dhat_k(mode) z^(T-k) over psi's history: block row 0 holds -Dhat_k at
    # block column k - 1, the shift below it
    crow, ccol = row, (lag - 1) * width + col
    shift = np.arange(width, size)
    best, best_mode, best_lam = -1.0, (0, 0), 0.0
    chunk = max(1, (1 << 26) // (16 * size * size))
    with one_blas_thread():
        for a in range(0, modes.size, chunk):
            m1, m2 = l1[modes[a:a + chunk]], l2[modes[a:a + chunk]]
            phase = np.exp(2j * np.pi * (np.outer(m1, d1) / L1 + np.outer(m2, d2) / L2))
            comp = np.zeros((m1.size, size, size), dtype=complex)
            np.add.at(comp, (slice(None), crow, ccol), -mean[None, :] * phase)
            comp[:, shift, shift - width] = 1.0
            lam = np.linalg.eigvals(comp)
            top = np.abs(lam).max(axis=1)
            i = int(np.argmax(top))
            if top[i] > best:
                best, best_mode = float(top[i]), (int(m1[i]), int(m2[i]))
                best_lam = complex(lam[i, int(np.argmax(np.abs(lam[i])))])
    # the dominant mode's null vector u of P(lambda) = lambda^T I + sum_k Dhat_k lambda^(T-k), for the lift
    phase = np.exp(2j * np.pi * (best_mode[0] * d1 / L1 + best_mode[1] * d2 / L2))
    P = np.zeros((width, width), dtype=complex)
    np.add.at(P, (row, col), mean * phase * best_lam ** (T - lag))
    P += best_lam ** T * np.eye(width)
    u = np.linalg.svd(P)[2][-1].conj()
    note = (f"exact through {n_cells} Fourier modes of the {lattice.describe()}, from the parts' columns: every "
            f"D_k is block-circulant to {asym:.1g} of its scale (tolerance {SYMMETRY_TOL:g}); dense companion "
            f"of {size} cells per mode")
    return PartitionedHealth(best, best, best, True, note), (best_mode, best_lam, u)


def _gather_matrix(client, loops, rho: float, n: int) -> sp.csr_array:
    parts = client.gather([client.submit(part_matrix, f, rho, pure=False) for f in loops])
    rows, cols, vals = (np.concatenate(x) for x in zip(*parts))
    return sp.csr_array((vals, (rows, cols)), shape=(n, n))


def _perron(P: sp.csr_array) -> float:
    """rho of a nonnegative sparse matrix (an estimate: dense below 2000, else ARPACK)."""
    if P.nnz == 0:
        return 0.0
    if P.shape[0] <= 2000:
        return float(np.abs(np.linalg.eigvals(P.toarray())).max())
    from scipy.sparse.linalg import eigs

    try:
        return float(np.abs(eigs(P, k=1, which="LM", return_eigenvectors=False, maxiter=20 * P.shape[0])).max())
    except Exception:    # ARPACK did not converge: the norm bound is an estimate from above
        return float(abs(P).sum(axis=0).max())


def _bound(client, loops, own_states, n: int, T: int, why: str) -> PartitionedHealth:
    """The Collatz-Wielandt upper bound on rho(|C|) >= rho(C).

    For psi's history x[j, l] = v_j rho^-(l-1) (v > 0, rho > 0), (|C| x) / x is rho on the shift's cells
    and rho (P(rho) v)_i / v_i on the newest ones, P(rho) = sum_k rho^-k |D_k|; so rho(|C|) <= rho *
    max(1, max_i (P(rho) v)_i / v_i) for every such pair. The parts assemble P(rho) from their columns
    (one sparse n x n matrix, the size of one D_k); rho is found where rho(P(rho)) = 1 (a secant in logs,
    a few rounds), then v solves (I - P(rho)) v = 1 and the ratio is computed from the parts' matrix."""
    from scipy.sparse.linalg import spsolve

    logs, rhos, rho, rounds = [], [], 1.0, 0
    for rounds in range(1, 30):
        f = _perron(_gather_matrix(client, loops, rho, n))
        if f == 0.0:
            return PartitionedHealth(0.0, 0.0, 0.0, True, "exact: every D_k = 0, every pole at 0")
        rhos.append(math.log(rho))
        logs.append(math.log(f))
        if abs(logs[-1]) <= 1e-10:
            break
        slope = (logs[-1] - logs[-2]) / (rhos[-1] - rhos[-2]) if len(logs) > 1 and rhos[-1] != rhos[-2] else -T
        rho = math.exp(rhos[-1] - logs[-1] / (slope if slope < -1e-3 else -1.0))
    upper, ratio, tries = math.inf, math.nan, 0
    for tries in range(1, 8):
        rho_c = rho * (1.0 + 1e-7 * 10 ** (tries - 1))
        P = _gather_matrix(client, loops, rho_c, n)
        v = spsolve(sp.csc_matrix(sp.identity(n) - P), np.ones(n))
        if np.all(np.isfinite(v)) and np.all(v > 0):
            ratio = float(np.max((P @ v) / v))
            upper = rho_c * max(1.0, ratio) * (1 + _ROUNDING)
            break
    note = (f"{why}; rigorous upper bound only: the Collatz-Wielandt bound of the nonnegative companion |C| "
            f"(|D_k| and the shift), rho(C) <= rho(|C|) <= rho max(1, max_i (P(rho) v)_i / v_i) with P(rho) = "
            f"sum_k rho^-k |D_k| assembled by the parts, rho = {rho:.6g} from {rounds} rounds, v from "
            f"(I - P(rho)) v = 1 (ratio {ratio:.6g})")
    return PartitionedHealth(upper, 0.0, upper, False, note)


def _lifted_residual(client, loops, own_states, context, dominant, T: int) -> float:
    """||P(lambda) x|| / ((|lambda|^T + sum_k |lambda|^(T-k) ||D_k||) ||x||) for the compiled D_k (the
    parts'), x the dominant mode's null vector lifted to every cell: x[cell q, slot r] = u_r e^(2 pi i l.q)."""
    lattice, cell_of, slot_of, _ = context
    (l1, l2), lam, u = dominant
    if lam == 0:
        return 0.0
    L1, L2 = lattice.periods
    q1, q2 = np.divmod(cell_of, L2)
    x = np.exp(2j * np.pi * (l1 * q1 / L1 + l2 * q2 / L2)) * u[slot_of]
    rows = client.gather([client.submit(part_rows, f, pure=False) for f in loops])
    shares = client.gather([client.submit(part_residual, f, x[s], lam, T, pure=False)
                            for f, s in zip(loops, own_states)])
    r = lam ** T * x
    row_sums = np.zeros((T, x.size))
    col_max = np.zeros(T)
    for rr, (contrib, cm, rs) in zip(rows, shares):
        np.add.at(r, rr, contrib)
        col_max = np.maximum(col_max, cm)
        for k in range(T):
            np.add.at(row_sums[k], rr, rs[k])
    norms = np.sqrt(col_max * row_sums.max(axis=1))           # >= ||D_k||_2
    scale = abs(lam) ** T + float(np.sum(abs(lam) ** (T - np.arange(1, T + 1)) * norms))
    return float(np.linalg.norm(r) / (scale * np.linalg.norm(x)))


def partitioned_health(client, loops, shared, exact_first: bool = True) -> PartitionedHealth:
    """The radius of the implemented loop from the parts' PartLoop futures (module docstring)."""
    plant, T = shared.plant, int(shared.problem.T)
    own_states = [np.flatnonzero(np.isin(plant.state_node, shared.partition.nodes(p)))
                  for p in range(shared.partition.n_parts)]
    why = "no Fourier path"
    if exact_first:
        context, reason = symmetry_context(plant)
        if context is not None:
            ctx = client.scatter(context, broadcast=True, hash=False)
            shares = client.gather([client.submit(part_symbol, f, ctx, pure=False) for f in loops])
            got = _modal(shares, context, T)
            if not isinstance(got, str):
                health, dominant = got
                residual = _lifted_residual(client, loops, own_states, context, dominant, T)
                if residual <= RESIDUAL_TOL:
                    return PartitionedHealth(health.value, health.lower, health.upper, True,
                                             f"{health.note}; the dominant eigenpair solves the compiled D_k to "
                                             f"{residual:.1g} relative")
                got = (f"the dominant mode's eigenpair solves the compiled D_k only to {residual:.2g} relative "
                       f"(above {RESIDUAL_TOL:g})")
            reason = got
        why = f"no Fourier path: {reason}"
    return _bound(client, loops, own_states, plant.n_states, T, why)
