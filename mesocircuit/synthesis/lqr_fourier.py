"""The normalizing LQR reference at any size: exact through the discrete Fourier decomposition for
plants that are block-circulant under a node lattice's translations (homogeneous rings, with actuators
every g-th node; homogeneous tori; see synthesis.symmetry), dense (O(n^3)) up to LQR_REFERENCE_LIMIT
states, otherwise skipped with the reason.

Symmetry is checked, not assumed (symmetry.node_symmetry). The L1 x L2 cells of the lattice then form
the group Z_L1 x Z_L2; the unitary 2-D block DFT turns every matrix into L1*L2 independent blocks, the
symbol at frequency (l1, l2) being sum over cell offsets (d1, d2) of a_(d1,d2) w1^(l1 d1) w2^(l2 d2), so
the Riccati solution is block-diagonal in the Fourier basis and J_LQR = trace(X) = sum over frequencies
of trace(X_l), each X_l from a small complex DARE (solved together, batched doubling). A ring is the
lattice 1 x N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InfeasibleError, SolverError
from mesocircuit.synthesis.lqr import LQR_REFERENCE_LIMIT, lqr_gain
from mesocircuit.linalg.symmetry import NodeLattice, node_symmetry

__all__ = ["LqrReference", "lqr_reference", "fourier_lqr_cost", "cell_indices", "fourier_symbol", "conj_transpose",
           "batched_dare"]


@dataclass(frozen=True)
class LqrReference:
    """J_LQR (None when skipped), how it was computed ('fourier', 'dense' or None) and a note."""

    cost: float | None
    method: str | None
    note: str


def lqr_reference(plant, Q: sp.csr_array, Ru: sp.csr_array, want: bool | None) -> LqrReference:
    """The reference for a synthesis report. `want` False: skipped; True: dense DARE whatever the
    size (unless the Fourier path applies); None: Fourier if the plant is symmetric, else dense up to
    LQR_REFERENCE_LIMIT states, else skipped."""
    if want is False:
        return LqrReference(None, None, "LQR reference not requested (lqr_reference = false)")
    lattice = node_symmetry(plant, Q, Ru)
    if lattice is not None:
        cost, cells, size = fourier_lqr_cost(plant, Q, Ru, lattice)
        return LqrReference(cost, "fourier", f"LQR reference exact through the discrete Fourier decomposition: the "
                            f"plant is block-circulant under the {lattice.describe()} ({cells} Riccati equations "
                            f"of {size} state{'s' if size != 1 else ''})")
    n = plant.n_states
    if want is None and n > LQR_REFERENCE_LIMIT:
        return LqrReference(None, None, f"LQR reference skipped: {n} states exceed the dense-DARE limit "
                            f"{LQR_REFERENCE_LIMIT} and the plant is not invariant under a cyclic node shift "
                            f"nor a 2-D lattice shift (A, B, Q, R_u differ between shifted nodes, e.g. a "
                            f"jittered or non-periodic plant), so no Fourier decomposition applies; set "
                            f"lqr_reference = true to force the dense O(n^3) solve")
    _, X = lqr_gain(plant.dense_A(), plant.dense_B(), Q.toarray(), Ru.toarray())
    return LqrReference(float(np.trace(X)), "dense", f"LQR reference from the dense DARE ({n} states)")


def cell_indices(owner: np.ndarray, lattice: NodeLattice) -> np.ndarray:
    """(cells, per-cell) indices of the index space `owner` (a node per index: states, actuators, sensors)
    on the lattice's cells: row q holds the indices of cell q's nodes, node after node (each
    node's in their stable order); every cell's node k owns as many indices as cell 0's node k."""
    N = lattice.rows * lattice.cols
    order = np.argsort(owner, kind="stable")
    starts = np.searchsorted(owner[order], np.arange(N + 1))
    nodes = lattice.cell_node_table()
    counts = np.diff(starts)[nodes[0]]
    slot = np.repeat(np.arange(nodes.shape[1]), counts)              # which node of the cell
    rank = np.arange(slot.size) - np.repeat(np.cumsum(counts) - counts, counts)
    return order[starts[nodes[:, slot]] + rank[None, :]]


def fourier_symbol(mat: sp.csr_array, row_cells: np.ndarray, col_cells: np.ndarray, periods) -> np.ndarray:
    """Fourier blocks sum_d a_d w1^(l1 d1) w2^(l2 d2) of a block-circulant matrix, frequency
    l = l1*L2 + l2: (L1*L2, r, c) complex."""
    L1, L2 = periods
    L = L1 * L2
    col_cell = np.full(mat.shape[1], -1, dtype=np.int64)
    col_pos = np.full(mat.shape[1], -1, dtype=np.int64)
    col_cell[col_cells.ravel()] = np.repeat(np.arange(L), col_cells.shape[1])
    col_pos[col_cells.ravel()] = np.tile(np.arange(col_cells.shape[1]), L)
    rows = sp.csr_array(mat)[row_cells[0]].tocoo()               # the couplings of cell 0
    out = np.zeros((L, row_cells.shape[1], col_cells.shape[1]), dtype=complex)
    d1, d2 = np.divmod(col_cell[rows.col], L2)                   # the cell offsets (cell 0 is at (0, 0))
    l1, l2 = np.divmod(np.arange(L), L2)
    phase = np.exp(2j * np.pi * (np.outer(l1, d1) / L1 + np.outer(l2, d2) / L2))   # (L, entries)
    np.add.at(out, (slice(None), rows.row, col_pos[rows.col]), rows.data[None, :] * phase)
    return out


def fourier_lqr_cost(plant, Q: sp.csr_array, Ru: sp.csr_array, symmetry) -> tuple[float, int, int]:
    """J_LQR = trace(X) for a plant invariant under `symmetry` (a NodeLattice, or an int g for the 1-D
    shift v -> v + g); (cost, cells, cell states)."""
    from mesocircuit.core.threads import one_blas_thread

    lattice = symmetry if isinstance(symmetry, NodeLattice) else NodeLattice(1, plant.n_nodes, 1, int(symmetry))
    xs = cell_indices(plant.state_node, lattice)
    us = cell_indices(plant.actuator_node, lattice)
    p = lattice.periods
    A_l, B_l = fourier_symbol(plant.A, xs, xs, p), fourier_symbol(plant.B, xs, us, p)
    Q_l, R_l = fourier_symbol(Q, xs, xs, p), fourier_symbol(Ru, us, us, p)
    with one_blas_thread():
        X = batched_dare(A_l, B_l, Q_l, R_l)
    return float(np.trace(X, axis1=1, axis2=2).real.sum()), xs.shape[0], xs.shape[1]


def conj_transpose(mats: np.ndarray) -> np.ndarray:
    """The conjugate transpose of each matrix of a stack (..., r, c) -> (..., c, r)."""
    return np.conj(mats.transpose(0, 2, 1))


def batched_dare(A, B, Q, R, tol=1e-13, max_iter=80) -> np.ndarray:
    """Stabilizing solutions of X = A^H X A - A^H X B (R + B^H X B)^-1 B^H X A + Q for a stack of
    small complex problems (structure-preserving doubling, all frequencies at once), verified: each
    closed loop A + BK must be stable and each Riccati residual small."""
    L, n = A.shape[0], A.shape[1]
    _require_stabilizable(A, B)
    if B.shape[2] == 0:
        G = np.zeros_like(A)
    else:
        G = B @ np.linalg.solve(R, conj_transpose(B))
    Ak, Gk, Hk = A.copy(), G, Q.copy()
    eye = np.broadcast_to(np.eye(n), A.shape)
    for _ in range(max_iter):
        W = eye + Gk @ Hk
        WA = np.linalg.solve(W, Ak)
        WG = np.linalg.solve(W, Gk)
        H_next = Hk + conj_transpose(Ak) @ Hk @ WA
        G_next = Gk + Ak @ WG @ conj_transpose(Ak)
        Ak = Ak @ WA
        change = np.abs(H_next - Hk).max()
        Gk, Hk = (G_next + conj_transpose(G_next)) / 2, (H_next + conj_transpose(H_next)) / 2
        if not np.all(np.isfinite(Hk)):
            break
        if change <= tol * max(1.0, float(np.abs(Hk).max())):
            break
    X = Hk
    if not np.all(np.isfinite(X)):
        raise _not_stabilizable("the doubling iteration diverged")
    if B.shape[2]:
        K = -np.linalg.solve(R + conj_transpose(B) @ X @ B, conj_transpose(B) @ X @ A)
        Acl = A + B @ K
    else:
        K, Acl = None, A
    rho = float(np.abs(np.linalg.eigvals(Acl)).max())
    if rho >= 1.0:
        raise _not_stabilizable(f"a Fourier mode's LQR closed loop has spectral radius {rho:.4f}")
    lhs = conj_transpose(Acl) @ X @ Acl + Q + (0 if K is None else conj_transpose(K) @ R @ K)
    residual = float(np.abs(lhs - X).max())
    if residual > 1e-8 * max(1.0, float(np.abs(X).max())):
        raise SolverError(f"the Fourier Riccati solutions did not converge (residual {residual:.3g})",
                          status="not_converged")
    return X


def _require_stabilizable(A, B, tol=1e-10, chunk_bytes=2**25) -> None:
    """PBH test of every Fourier block: rank [A_l - lambda I, B_l] = n at each eigenvalue |lambda| >= 1.
    A mode the actuators miss exactly (e.g. on the nodes between actuators) is reached at round-off
    level in the complex blocks, and the doubling would return a finite, meaningless X ~ 1e31 for it."""
    n = A.shape[1]
    lam = np.linalg.eigvals(A)
    freq, which = np.nonzero(np.abs(lam) >= 1.0 - 1e-12)
    scale = 1.0 + float(np.abs(A).max()) + float(np.abs(B).max(initial=0.0))
    step = max(1, chunk_bytes // (16 * n * (n + B.shape[2])))
    for lo in range(0, freq.size, step):
        f, w = freq[lo:lo + step], which[lo:lo + step]
        pencil = np.concatenate([A[f] - lam[f, w][:, None, None] * np.eye(n), B[f]], axis=2)
        sigma = np.linalg.svd(pencil, compute_uv=False)[:, -1]
        bad = np.flatnonzero(sigma <= tol * scale)
        if bad.size:
            k = bad[0]
            raise _not_stabilizable(f"Fourier mode {int(f[k])} has an eigenvalue of modulus "
                                    f"{abs(lam[f[k], w[k]]):.4f} >= 1 that no actuator reaches")


def _not_stabilizable(why: str) -> InfeasibleError:
    return InfeasibleError(
        f"the Riccati equation has no stabilizing solution ({why})",
        cause="the plant is not stabilizable with these actuators (an unstable mode they cannot reach)",
        remedy="actuate more nodes, or lower the spectral radius so that unreachable modes are stable",
    )
