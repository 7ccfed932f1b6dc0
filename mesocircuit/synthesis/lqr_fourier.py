"""The normalizing LQR reference at any size: exact through the discrete Fourier decomposition for
plants that are block-circulant under a cyclic node shift (homogeneous rings, with actuators every
g-th node), dense (O(n^3)) up to LQR_REFERENCE_LIMIT states, otherwise skipped with the reason.

Symmetry is checked, not assumed: the node map v -> v + g (mod N) must carry A, B, Q and R_u onto
themselves (entry by entry, up to 1e-14 relative). The N/g cells of g consecutive nodes then form a
cyclic group; the unitary block DFT turns every matrix into N/g independent blocks, so the Riccati
solution is block-diagonal in the Fourier basis and J_LQR = trace(X) = sum over frequencies of
trace(X_l), each X_l from a small complex DARE (solved together, batched doubling).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.errors import InfeasibleError, SolverError
from mesocircuit.synthesis.lqr import LQR_REFERENCE_LIMIT, lqr_gain

__all__ = ["LqrReference", "lqr_reference", "cyclic_shift", "fourier_lqr_cost"]

# the largest cell (states of g consecutive nodes) worth a Fourier decomposition
MAX_CELL_STATES = 64
_INVARIANCE_TOL = 1e-14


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
    shift = cyclic_shift(plant, Q, Ru)
    if shift is not None:
        cost, cells, size = fourier_lqr_cost(plant, Q, Ru, shift)
        return LqrReference(cost, "fourier", f"LQR reference exact through the discrete Fourier decomposition: the "
                            f"plant is block-circulant under the {shift}-node shift ({cells} Riccati equations "
                            f"of {size} states)")
    n = plant.n_states
    if want is None and n > LQR_REFERENCE_LIMIT:
        return LqrReference(None, None, f"LQR reference skipped: {n} states exceed the dense-DARE limit "
                            f"{LQR_REFERENCE_LIMIT} and the plant is not invariant under a cyclic node shift "
                            f"(A, B, Q, R_u differ between shifted nodes, e.g. a jittered or non-periodic "
                            f"plant), so no Fourier decomposition applies; set lqr_reference = true to force "
                            f"the dense O(n^3) solve")
    _, X = lqr_gain(plant.dense_A(), plant.dense_B(), Q.toarray(), Ru.toarray())
    return LqrReference(float(np.trace(X)), "dense", f"LQR reference from the dense DARE ({n} states)")


def _members(owner: np.ndarray, n_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices grouped by node (stable), and the start of each node's group."""
    order = np.argsort(owner, kind="stable")
    starts = np.searchsorted(owner[order], np.arange(n_nodes + 1))
    return order, starts


def _index_map(owner: np.ndarray, n_nodes: int, g: int) -> np.ndarray | None:
    """The permutation sending the i-th index of node v to the i-th index of node v + g (mod N),
    or None when the two nodes own different numbers of them."""
    order, starts = _members(owner, n_nodes)
    counts = np.diff(starts)
    if not np.array_equal(counts, np.roll(counts, -g)):
        return None
    rank = np.empty(owner.size, dtype=np.int64)
    rank[order] = np.arange(owner.size) - np.repeat(starts[:-1], counts)
    target_node = (owner + g) % n_nodes
    return order[starts[target_node] + rank]


def _invariant(mat: sp.csr_array, rows: np.ndarray, cols: np.ndarray) -> bool:
    coo = sp.coo_array(mat)
    moved = sp.csr_array((coo.data, (rows[coo.row], cols[coo.col])), shape=mat.shape)
    diff = abs(sp.csr_array(mat) - moved)
    scale = float(np.abs(coo.data).max(initial=0.0))
    return float(diff.max()) <= _INVARIANCE_TOL * max(scale, 1e-300) if diff.nnz else True


def cyclic_shift(plant, Q: sp.csr_array, Ru: sp.csr_array) -> int | None:
    """The smallest g < N dividing N such that v -> v + g (mod N) leaves A, B, Q, R_u invariant
    (with cells of at most MAX_CELL_STATES states), or None."""
    N = plant.n_nodes
    for g in range(1, N // 2 + 1):
        if N % g or N // g < 2:
            continue
        cell_states = g * plant.n_states // N
        if cell_states > MAX_CELL_STATES:
            break
        xmap = _index_map(plant.state_node, N, g)
        umap = _index_map(plant.actuator_node, N, g)
        if xmap is None or umap is None:
            continue
        if (_invariant(plant.A, xmap, xmap) and _invariant(plant.B, xmap, umap)
                and _invariant(Q, xmap, xmap) and _invariant(Ru, umap, umap)):
            return g
    return None


def _cells(owner: np.ndarray, N: int, g: int) -> np.ndarray:
    """(N/g, per-cell) indices: cell c holds the indices of nodes c*g .. c*g + g - 1, node-major."""
    order, starts = _members(owner, N)
    per_cell = (starts[g] - starts[0]) if N else 0
    first = starts[np.arange(0, N, g)]
    return order[first[:, None] + np.arange(per_cell)[None, :]]


def _symbol(mat: sp.csr_array, row_cells: np.ndarray, col_cells: np.ndarray) -> np.ndarray:
    """Fourier blocks sum_d a_d w^(l d) of a block-circulant matrix, l = 0..L-1: (L, r, c) complex."""
    L = row_cells.shape[0]
    col_cell = np.full(mat.shape[1], -1, dtype=np.int64)
    col_pos = np.full(mat.shape[1], -1, dtype=np.int64)
    col_cell[col_cells.ravel()] = np.repeat(np.arange(L), col_cells.shape[1])
    col_pos[col_cells.ravel()] = np.tile(np.arange(col_cells.shape[1]), L)
    rows = sp.csr_array(mat)[row_cells[0]].tocoo()               # the couplings of cell 0
    out = np.zeros((L, row_cells.shape[1], col_cells.shape[1]), dtype=complex)
    phase = np.exp(2j * np.pi * np.outer(np.arange(L), col_cell[rows.col]) / L)   # (L, entries)
    for e in range(rows.nnz):
        out[:, rows.row[e], col_pos[rows.col[e]]] += rows.data[e] * phase[:, e]
    return out


def fourier_lqr_cost(plant, Q: sp.csr_array, Ru: sp.csr_array, g: int) -> tuple[float, int, int]:
    """J_LQR = trace(X) for a plant invariant under the g-node shift; (cost, cells, cell states)."""
    from threadpoolctl import threadpool_limits

    N = plant.n_nodes
    xs = _cells(plant.state_node, N, g)
    us = _cells(plant.actuator_node, N, g)
    A_l, B_l = _symbol(plant.A, xs, xs), _symbol(plant.B, xs, us)
    Q_l, R_l = _symbol(Q, xs, xs), _symbol(Ru, us, us)
    with threadpool_limits(1):
        X = _batched_dare(A_l, B_l, Q_l, R_l)
    return float(np.trace(X, axis1=1, axis2=2).real.sum()), xs.shape[0], xs.shape[1]


def _h(mats: np.ndarray) -> np.ndarray:
    return np.conj(mats.transpose(0, 2, 1))


def _batched_dare(A, B, Q, R, tol=1e-13, max_iter=80) -> np.ndarray:
    """Stabilizing solutions of X = A^H X A - A^H X B (R + B^H X B)^-1 B^H X A + Q for a stack of
    small complex problems (structure-preserving doubling, all frequencies at once), verified: each
    closed loop A + BK must be stable and each Riccati residual small."""
    L, n = A.shape[0], A.shape[1]
    if B.shape[2] == 0:
        G = np.zeros_like(A)
    else:
        G = B @ np.linalg.solve(R, _h(B))
    Ak, Gk, Hk = A.copy(), G, Q.copy()
    eye = np.broadcast_to(np.eye(n), A.shape)
    for _ in range(max_iter):
        W = eye + Gk @ Hk
        WA = np.linalg.solve(W, Ak)
        WG = np.linalg.solve(W, Gk)
        H_next = Hk + _h(Ak) @ Hk @ WA
        G_next = Gk + Ak @ WG @ _h(Ak)
        Ak = Ak @ WA
        change = np.abs(H_next - Hk).max()
        Gk, Hk = (G_next + _h(G_next)) / 2, (H_next + _h(H_next)) / 2
        if not np.all(np.isfinite(Hk)):
            break
        if change <= tol * max(1.0, float(np.abs(Hk).max())):
            break
    X = Hk
    if not np.all(np.isfinite(X)):
        raise _not_stabilizable("the doubling iteration diverged")
    if B.shape[2]:
        K = -np.linalg.solve(R + _h(B) @ X @ B, _h(B) @ X @ A)
        Acl = A + B @ K
    else:
        K, Acl = None, A
    rho = float(np.abs(np.linalg.eigvals(Acl)).max())
    if rho >= 1.0:
        raise _not_stabilizable(f"a Fourier mode's LQR closed loop has spectral radius {rho:.4f}")
    lhs = _h(Acl) @ X @ Acl + Q + (0 if K is None else _h(K) @ R @ K)
    residual = float(np.abs(lhs - X).max())
    if residual > 1e-8 * max(1.0, float(np.abs(X).max())):
        raise SolverError(f"the Fourier Riccati solutions did not converge (residual {residual:.3g})",
                          status="not_converged")
    return X


def _not_stabilizable(why: str) -> InfeasibleError:
    return InfeasibleError(
        f"the Riccati equation has no stabilizing solution ({why})",
        cause="the plant is not stabilizable with these actuators (an unstable mode they cannot reach)",
        remedy="actuate more nodes, or lower the spectral radius so that unreachable modes are stable",
    )
