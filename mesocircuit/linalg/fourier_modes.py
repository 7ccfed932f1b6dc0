"""The implemented loop's radius through its Fourier modes: when the kept gains are block-circulant under
a node translation (the built-in ring, chain-free torus and grid families, actuated every g-th node), the
roots of det(z^K I + sum_k D_k z^(K-k)) are those of one small complex polynomial matrix per mode, whose
companion is solved densely (batched), exactly, at any size. This module owns that path (`modal_companion
_radius`) and the check it rests on: every D_k is compared with its projection onto the block-circulant
matrices, entry by entry, and the path is refused (with the reason) when they differ by more than
SYMMETRY_TOL of the D_k's scale.

The candidate translation comes from the plant (synthesis.symmetry.node_symmetry on A and B), the proof
from the gains: the D_k are averaged over the group (their closest block-circulant matrices, D-bar_k), and
D_k - D-bar_k is measured. The radius found is exact for D-bar; a posteriori the dominant mode's eigenpair
is lifted to the full index space and its relative residual against the compiled D_k themselves (not
D-bar) is computed and must be at most RESIDUAL_TOL (a backward error in the sense of Tisseur, 2000).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["SYMMETRY_TOL", "RESIDUAL_TOL", "ModalRadius", "index_cells", "modal_companion_radius"]

# the kept D_k count as block-circulant when they differ from their group average by at most this, relative
# to their largest entry: ~5e4 unit round-offs, 100x what the solvers leave (1.1e-13 measured on the
# output-feedback ring at 64 and 10^3 nodes), and below any gain the compile tolerance keeps (1e-10)
SYMMETRY_TOL = 1e-11
# the dominant eigenpair, lifted to the full loop, must solve the compiled polynomial to this (relative)
RESIDUAL_TOL = 1e-9
# modes per batched eigenvalue call (bounds memory: modes x cells^2 complex entries)
_MODE_CHUNK_BYTES = 2 ** 26


@dataclass(frozen=True)
class ModalRadius:
    """`radius` (None when the Fourier path does not apply, `reason` says why), `asymmetry` (max |D_k -
    D-bar_k| / max |D_k|), the number of `modes` and of `solved` ones (conjugate pairs share a radius),
    the per-mode companion size `cells`, the dominant pair's relative `residual`, and `what` (the group)."""

    radius: float | None
    reason: str
    asymmetry: float = np.nan
    modes: int = 0
    solved: int = 0
    cells: int = 0
    residual: float = np.nan
    what: str = ""

    @property
    def note(self) -> str:
        if self.radius is None:
            return self.reason
        return (f"exact through {self.modes} Fourier modes of the {self.what} ({self.solved} solved, conjugates "
                f"share a radius; dense companion of {self.cells} cells each): every D_k is block-circulant to "
                f"{self.asymmetry:.1g} of its scale (tolerance {SYMMETRY_TOL:g}); the dominant eigenpair solves "
                f"the compiled D_k to {self.residual:.1g} relative")


def index_cells(owner: np.ndarray, lattice) -> np.ndarray | None:
    """(cells, per cell) table of indices (states, or any index space with a node per index): row q holds
    cell q's indices, node after node, each node's in stable order; None when cells differ in how many
    indices their nodes own (then no translation maps the index space onto itself)."""
    owner = np.asarray(owner, dtype=np.int64)
    N = lattice.rows * lattice.cols
    order = np.argsort(owner, kind="stable")
    starts = np.searchsorted(owner[order], np.arange(N + 1))
    counts_all = np.diff(starts)
    nodes = lattice.cell_node_table()
    if not np.all(counts_all[nodes] == counts_all[nodes[0]][None, :]):
        return None
    counts = counts_all[nodes[0]]
    slot = np.repeat(np.arange(nodes.shape[1]), counts)
    rank = np.arange(slot.size) - np.repeat(np.cumsum(counts) - counts, counts)
    return order[starts[nodes[:, slot]] + rank[None, :]]


def _lattice_of(plant):
    """The plant's node translation (smallest cell), from A and B only, or None with the reason."""
    from mesocircuit.linalg.symmetry import node_symmetry

    if any(getattr(plant, key, None) is None for key in ("state_node", "actuator_node", "A", "B")):
        return None, "no Fourier path: the plant's node maps or matrices are unknown"
    n, m = plant.A.shape[0], plant.B.shape[1]
    lattice = node_symmetry(plant, sp.identity(n, format="csr"), sp.identity(m, format="csr"))
    if lattice is None:
        return None, "no Fourier path: the plant (A, B) is not invariant under a node translation"
    return lattice, ""


def modal_companion_radius(D: list, plant, owner: np.ndarray | None = None) -> ModalRadius:
    """Spectral radius of psi(t) = -sum_k D_k psi(t - k) (D = [D_1 .. D_K], sparse, over an index space
    whose index i belongs to node owner[i]; default the plant's state_node) through the Fourier modes of
    the plant's node translation, or a ModalRadius with radius None and the reason it does not apply."""
    lattice, why = _lattice_of(plant)
    if lattice is None:
        return ModalRadius(None, why)
    owner = plant.state_node if owner is None else owner
    cells = index_cells(owner, lattice)
    if cells is None:
        return ModalRadius(None, "no Fourier path: the loop's indices are not spread evenly over the cells")
    present = [k for k, d in enumerate(D, start=1) if d.nnz]
    if not present:
        return ModalRadius(0.0, "", 0.0, lattice.n_cells, 0, 0, 0.0, lattice.describe())
    blocks = _circulant_blocks(D, present, cells, lattice)
    if blocks.asymmetry > SYMMETRY_TOL:
        return ModalRadius(None, f"no Fourier path: the kept gains break the {lattice.describe()} (the D_k differ "
                           f"from their block-circulant average by {blocks.asymmetry:.2g} of their scale, above "
                           f"{SYMMETRY_TOL:g}; e.g. gains dropped at some nodes and kept at their images)",
                           blocks.asymmetry)
    g = int(np.gcd.reduce(present))
    radius, mode, lam, size, solved = _solve_modes(blocks, g, lattice)
    residual = _lifted_residual(D, present, blocks, cells, lattice, mode, lam)
    if not residual <= RESIDUAL_TOL:
        return ModalRadius(None, f"no Fourier path: the dominant mode's eigenpair solves the compiled D_k only to "
                           f"{residual:.2g} relative (above {RESIDUAL_TOL:g})", blocks.asymmetry)
    return ModalRadius(float(radius), "", blocks.asymmetry, lattice.n_cells, solved, size, residual,
                       lattice.describe())


@dataclass(frozen=True)
class _Blocks:
    """The group average of the D_k as entries (lag k, cell offset d, row slot r, column slot c) -> value."""

    lag: np.ndarray
    offset: np.ndarray
    row: np.ndarray
    col: np.ndarray
    value: np.ndarray
    width: int                 # indices per cell
    asymmetry: float


def _circulant_blocks(D, present, cells, lattice) -> _Blocks:
    L1, L2 = lattice.periods
    n_cells, width = cells.shape
    cell_of = np.empty(cells.size, dtype=np.int64)
    slot_of = np.empty(cells.size, dtype=np.int64)
    cell_of[cells.ravel()] = np.repeat(np.arange(n_cells), width)
    slot_of[cells.ravel()] = np.tile(np.arange(width), n_cells)
    keys, vals = [], []
    for k in present:
        c = sp.coo_array(D[k - 1])
        c.sum_duplicates()
        a1, a2 = np.divmod(cell_of[c.row], L2)
        b1, b2 = np.divmod(cell_of[c.col], L2)
        d = ((b1 - a1) % L1) * L2 + (b2 - a2) % L2
        keys.append(((k * n_cells + d) * width + slot_of[c.row]) * width + slot_of[c.col])
        vals.append(c.data)
    keys, vals = np.concatenate(keys), np.concatenate(vals)
    uniq, inverse = np.unique(keys, return_inverse=True)
    mean = np.bincount(inverse, weights=vals, minlength=uniq.size) / n_cells   # missing entries are 0
    count = np.bincount(inverse, minlength=uniq.size)
    scale = float(np.abs(vals).max(initial=0.0))
    dev = float(np.abs(vals - mean[inverse]).max(initial=0.0))
    partial = count < n_cells
    if np.any(partial):
        dev = max(dev, float(np.abs(mean[partial]).max()))
    rest, rc = np.divmod(uniq, width)
    rest, rr = np.divmod(rest, width)
    lag, off = np.divmod(rest, n_cells)
    return _Blocks(lag, off, rr, rc, mean, width, dev / scale if scale > 0 else 0.0)


def _representatives(lattice) -> tuple[np.ndarray, np.ndarray]:
    """The modes l = l1*L2 + l2 with one of each conjugate pair (l, -l): a real loop's modes -l and l have
    conjugate polynomials, so equal radii. Returns (modes, (l1, l2) as an (n, 2) array)."""
    L1, L2 = lattice.periods
    l1, l2 = np.divmod(np.arange(L1 * L2), L2)
    mirror = ((-l1) % L1) * L2 + (-l2) % L2
    keep = np.arange(L1 * L2) <= mirror
    return np.flatnonzero(keep), np.stack([l1[keep], l2[keep]], axis=1)


def _layout(blocks: _Blocks, g: int):
    """The per-mode companion's structure, shared by every mode: slot j keeps psi_j back to its largest
    lag read (in units of g); rows, cols of the entries -symbol(k)[r, c] and of the shift's ones."""
    width = blocks.width
    lag = blocks.lag // g
    L = np.zeros(width, dtype=np.int64)
    np.maximum.at(L, blocks.col, lag)
    offset = np.r_[0, np.cumsum(L)[:-1]]
    size = int(L.sum())
    keep = L[blocks.row] >= 1          # a slot nothing reads back has no dynamics of its own
    rows = offset[blocks.row[keep]]
    cols = offset[blocks.col[keep]] + lag[keep] - 1
    chain = np.repeat(offset, L) + np.concatenate([np.arange(n) for n in L]) if size else np.zeros(0, np.int64)
    cell_lag = np.concatenate([np.arange(1, n + 1) for n in L]) if size else np.zeros(0, np.int64)
    shift = chain[cell_lag >= 2]
    return keep, rows, cols, shift, size


def _phase(modes_l: np.ndarray, offsets: np.ndarray, lattice) -> np.ndarray:
    L1, L2 = lattice.periods
    d1, d2 = np.divmod(offsets, L2)
    return np.exp(2j * np.pi * (np.outer(modes_l[:, 0], d1) / L1 + np.outer(modes_l[:, 1], d2) / L2))


def _solve_modes(blocks: _Blocks, g: int, lattice):
    """max over modes of the per-mode companion's radius (batched dense eigenvalues, one BLAS thread):
    (radius, the dominant mode's (l1, l2), its eigenvalue lambda in z, companion size, modes solved)."""
    from mesocircuit.core.threads import one_blas_thread

    keep, rows, cols, shift, size = _layout(blocks, g)
    modes, ls = _representatives(lattice)
    if size == 0:
        return 0.0, ls[0], 0.0, 0, modes.size
    # entries with equal (row, col) (the same lag and slots, different offsets) add up in the symbol
    key = rows * size + cols
    uniq, where = np.unique(key, return_inverse=True)
    value = -blocks.value[keep]
    offsets = blocks.offset[keep]
    chunk = max(1, _MODE_CHUNK_BYTES // (16 * size * size))
    best, best_mode, best_lam = -1.0, ls[0], 0.0
    with one_blas_thread():
        for lo in range(0, modes.size, chunk):
            part = ls[lo:lo + chunk]
            entries = _phase(part, offsets, lattice) * value[None, :]            # (modes, entries)
            summed = np.zeros((part.shape[0], uniq.size), dtype=complex)
            np.add.at(summed, (slice(None), where), entries)
            comp = np.zeros((part.shape[0], size, size), dtype=complex)
            comp[:, uniq // size, uniq % size] = summed
            comp[:, shift, shift - 1] = 1.0
            lam = np.linalg.eigvals(comp)
            mag = np.abs(lam)
            top = mag.max(axis=1)
            i = int(np.argmax(top))
            if top[i] > best:
                best, best_mode = float(top[i]), part[i]
                best_lam = complex(lam[i, int(np.argmax(mag[i]))])
    if g > 1:   # lambda is an eigenvalue in zeta = z^g: any g-th root is one in z
        return best ** (1.0 / g), best_mode, best_lam ** (1.0 / g) if best_lam else 0.0, size, modes.size
    return best, best_mode, best_lam, size, modes.size


def _lifted_residual(D, present, blocks: _Blocks, cells, lattice, mode, lam) -> float:
    """||P(lambda) x|| / (sum_k |lambda|^(K-k) ||D_k|| + |lambda|^K) / ||x|| for the compiled (not
    averaged) D_k, x the dominant mode's null vector of its symbol polynomial lifted to every cell:
    x[cell q, slot r] = u_r exp(2 pi i l.q)."""
    K = max(present)
    width = blocks.width
    lam = complex(lam)
    if lam == 0:
        return 0.0
    ls = np.asarray(mode)[None, :]
    phase = _phase(ls, blocks.offset, lattice)[0]
    P = np.zeros((width, width), dtype=complex)
    np.add.at(P, (blocks.row, blocks.col), blocks.value * phase * lam ** (K - blocks.lag))
    P += lam ** K * np.eye(width)
    u = np.linalg.svd(P)[2][-1].conj()
    L1, L2 = lattice.periods
    q1, q2 = np.divmod(np.arange(cells.shape[0]), L2)
    wave = np.exp(2j * np.pi * (ls[0, 0] * q1 / L1 + ls[0, 1] * q2 / L2))
    x = np.zeros(cells.size, dtype=complex)
    x[cells.ravel()] = (wave[:, None] * u[None, :]).ravel()
    r = lam ** K * x
    scale = abs(lam) ** K
    for k in present:
        r = r + lam ** (K - k) * (D[k - 1] @ x)
        a = abs(D[k - 1])
        norm = float(np.sqrt(a.sum(axis=0).max(initial=0.0) * a.sum(axis=1).max(initial=0.0)))  # >= ||D_k||_2
        scale += abs(lam) ** (K - k) * norm
    return float(np.linalg.norm(r) / (scale * np.linalg.norm(x)))
