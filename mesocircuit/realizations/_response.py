"""The maps-level response driver (moved from graph/execute.py): the plant (A, B) in closed loop with
a controller given as a per-step rule on sparse rows, on a unit impulse w(0) = e_j at every state j,
in blocks of impulses. Each realization module supplies its rule (its realization equations); the
compiler prices its tolerance with it before any graph exists, and, being independent of the graph
executors, it cross-checks them (the realization check must agree with that price).

Entries below eps^2 * (largest map entry, at least 1), about 5e-32 of it, are dropped as they appear:
round-off of round-off (a grid's responses otherwise fill the whole network with values of 1e-200
within 20 steps), 15 orders of magnitude below the smallest error the price reports."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["run_response", "as_rows"]


def as_rows(mat, transposed: bool) -> sp.csr_array:
    """`mat`^T as CSR (or `mat` itself when it is given transposed already)."""
    return sp.csr_array(mat) if transposed else sp.csr_array(sp.csr_array(mat).T)


def run_response(A, B, scale_mats, controller, steps: int, chunk: int = 4096):
    """Generator of (j0, j1, X, U): X[k], U[k] (k = 0..steps) CSR with one row per impulse j0..j1-1.
    `controller(j0, j1, t, x, pruned)` returns u(t)^T rows (before pruning) from x(t)^T rows; it is
    created per block by calling controller(j0, j1) -> step function(t, x, pruned). `scale_mats`:
    the controller's matrices (their largest entry sets the pruning floor)."""
    n, m = B.shape
    At, Bt = sp.csr_array(sp.csr_array(A).T), sp.csr_array(sp.csr_array(B).T)
    scale = max([1.0] + [float(np.abs(mat.data).max(initial=0.0)) for mat in scale_mats])
    floor = np.finfo(float).eps ** 2 * scale

    def pruned(mat):
        mat = sp.csr_array(mat)
        small = np.abs(mat.data) < floor
        if small.any():
            mat.data[small] = 0.0
            mat.eliminate_zeros()
        return mat

    for j0 in range(0, n, chunk):
        j1 = min(n, j0 + chunk)
        c = j1 - j0
        impulse = sp.csr_array((np.ones(c), (np.arange(c), np.arange(j0, j1))), shape=(c, n))
        step = controller(j0, j1)
        X, U = [sp.csr_array((c, n))], []
        for t in range(steps + 1):
            x = X[t]
            U.append(pruned(step(t, x, pruned)))
            nxt = x @ At + U[t] @ Bt
            X.append(pruned(nxt + impulse if t == 0 else nxt))
        yield j0, j1, X[:steps + 1], U
