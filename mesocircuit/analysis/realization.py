"""Realization check: executing the graph with its plant on an impulse at every state reproduces the
closed-loop maps it was compiled from (x(k) = R(k) e_j, u(k) = M(k) e_j), up to T, and zero after T
for FIR problems (conventions section 6). A design of approximate localization is compared with its controller's
response up to T only, FIR or not: its loop feeds back the designed Delta (conventions section 7), so its
response does not end at T even when Delta(T) = 0."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.analysis.structure import check_maps
from mesocircuit.core.arrays import unique
from mesocircuit.core.errors import InputError
from mesocircuit.graph.execute import lower, run_steps
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.core.methods import Method

__all__ = ["RealizationReport", "check_realization", "color_columns", "impulse_weights", "BATCH_FLOATS",
           "GROUPING_THRESHOLD", "GROUPINGS"]

# floats of the executor's work vectors per batch of impulses (one column per run): bounds working
# memory (~512 MB); wide batches amortize each pass over the graph's sparse step (at 10^5 nodes the
# work vector has ~10^7 entries, so a narrow batch would reread the step once for every 2 runs)
BATCH_FLOATS = 64 * 2**20


# above this many states, "auto" superposes impulses whose designed responses do not overlap
GROUPING_THRESHOLD = 512
GROUPINGS = ("auto", "none", "support")


@dataclass(frozen=True, eq=False)
class RealizationReport:
    """`max_error`: the largest |executed - designed| over the compared steps and every impulse;
    `per_k[k]`: that maximum at step k, split into `per_k_R` (states) and `per_k_M` (inputs);
    steps k > T are compared against 0 for FIR maps and are NaN (not compared) otherwise.
    `columns`: the impulses checked; `runs`: executor runs (batch columns) used; `grouping`:
    "none" (one run per impulse) or "support" (impulses with disjoint designed responses superposed,
    each scaled by a weight in [1, 2) so that errors of different impulses cannot cancel; an error
    is then reported at up to twice its size)."""

    max_error: float
    per_k: np.ndarray
    per_k_R: np.ndarray
    per_k_M: np.ndarray
    steps: int
    horizon: int
    fir: bool
    columns: np.ndarray
    runs: int
    grouping: str


def check_realization(graph: SignalGraph, maps, steps: int | None = None, columns=None,
                      grouping: str = "auto") -> RealizationReport:
    """Run impulses w(0) = e_j (all j, or `columns`) on the vectorized executor, batched, and compare
    with `maps` (the ClosedLoopMaps the graph was compiled from: CompiledController.maps).
    `steps` defaults to T + 1 (k = 0..T), or 2 (T + 1) for FIR maps.
    `grouping` "auto" superposes non-overlapping impulses above GROUPING_THRESHOLD states."""
    maps = check_maps(graph, maps, "check_realization")
    if grouping not in GROUPINGS:
        raise InputError(f"grouping must be one of {GROUPINGS}, got {grouping!r}")
    T = maps.horizon
    approx = getattr(maps, "off_recursion", False)
    # LQR (u = K x) never has a finite response, whatever the problem's fir flag says; nor have maps off the
    # exact recursion (approximate localization: FIR there only pins Delta(T) = 0, and Delta(0..T-1) still
    # feed back; a refined controller)
    fir = bool(maps.problem.fir) and maps.method != Method.LQR and not approx
    n, m = maps.n_states, maps.n_inputs
    if steps is None:
        steps = 2 * (T + 1) if fir else T + 1
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise InputError(f"steps must be a positive integer, got {steps!r}")
    cols = np.arange(n) if columns is None else unique(np.asarray(columns, dtype=np.int64))
    if cols.size and (cols.min() < 0 or cols.max() >= n):
        raise InputError(f"columns must be state indices 0..{n - 1}")
    if grouping == "auto":
        grouping = "support" if n > GROUPING_THRESHOLD else "none"
    low = lower(graph)
    R_ref, M_ref = maps.R, maps.M
    if approx:   # maps off the exact recursion: their controller's response
        from mesocircuit.realizations.base import realization_of_graph
        from mesocircuit.synthesis.approx_local import designed_response

        R_ref, M_ref = designed_response(maps, realization_of_graph(graph, "check_realization"))
    compared = steps if fir else min(steps, T + 1)
    K = min(compared, T + 1)
    # run r applies impulse weights weight[c] at states cols[c] for the c with run_of[c] == r
    if grouping == "support":
        run_of = _color_disjoint(R_ref, M_ref, n, m, cols, K)
        weight = 1.0 + impulse_weights(cols)
    else:
        run_of = np.arange(cols.size)
        weight = np.ones(cols.size)
    n_runs = int(run_of.max(initial=-1)) + 1
    err_R = np.zeros(steps)
    err_M = np.zeros(steps)
    # each step is compared as it comes: only the work vector (n_v per run) is held, not the traces
    per_run = low.n_v + 2 * (n + m)
    batch = int(max(1, min(max(n_runs, 1), BATCH_FLOATS // max(per_run, 1))))
    for r0 in range(0, n_runs, batch):
        runs = np.arange(r0, min(n_runs, r0 + batch))
        sel = np.flatnonzero((run_of >= r0) & (run_of < r0 + runs.size))
        local = run_of[sel] - r0
        first = np.zeros((n, runs.size))
        first[cols[sel], local] = weight[sel]
        # impulse weights as a (n x runs) matrix: the designed response of the runs is R(k) @ E
        E = sp.csr_array((weight[sel], (cols[sel], local)), shape=(n, runs.size))
        # x(t) = v[:n]; the impulse w(0) enters x(1) = R(1) e_j
        for k, v, r in run_steps(low, lambda t: first if t == 0 else 0.0, compared, (runs.size,)):
            want_R = (R_ref[k] @ E).toarray() if k <= T else 0.0
            want_M = (M_ref[k] @ E).toarray() if k <= T else 0.0
            err_R[k] = max(err_R[k], float(np.abs(v[:n] - want_R).max(initial=0.0)))
            err_M[k] = max(err_M[k], float(np.abs(r[low.n_z:] - want_M).max(initial=0.0)))
    err_R[compared:] = np.nan
    err_M[compared:] = np.nan
    per_k = np.fmax(err_R, err_M)
    max_error = float(np.nanmax(per_k)) if compared else 0.0
    return RealizationReport(max_error=max_error, per_k=per_k, per_k_R=err_R, per_k_M=err_M, steps=int(steps),
                             horizon=T, fir=fir, columns=cols, runs=n_runs, grouping=grouping)


def impulse_weights(cols: np.ndarray) -> np.ndarray:
    """Deterministic pseudo-random weights in [0, 1), one per impulse (golden-ratio sequence): impulses sharing a
    batch column are scaled by 1 + these, so that their errors cannot cancel."""
    return np.mod(0.5 + cols * 0.6180339887498949, 1.0)


def _color_disjoint(R, M, n: int, m: int, cols: np.ndarray, K: int) -> np.ndarray:
    """Greedy coloring of the impulses: two share a color only if no state and no input is touched by
    both designed responses R(k), M(k) (any k < K). Returns the color (run) of each column."""
    touch = sp.csr_array((n + m, n), dtype=np.float64)
    for k in range(K):
        touch = touch + abs(sp.vstack([R[k], M[k]], format="csr"))
    touch = sp.csr_array(touch[:, cols])
    touch.data[:] = 1.0
    # an impulse always touches its own state (x(1) = e_j), even where R is not stored
    touch = sp.csr_array(touch + sp.csr_array((np.ones(cols.size), (cols, np.arange(cols.size))),
                                              shape=touch.shape))
    return color_columns(touch)


def color_columns(touch) -> np.ndarray:
    """Greedy coloring of the columns of a 0/1 sparse `touch` (rows: the signals compared, columns: the
    impulses): two columns share a color only if no row is touched by both. The color of each column."""
    touch = sp.csr_array(touch)
    conflict = sp.csr_array(touch.T @ touch)
    indptr, indices = conflict.indptr, conflict.indices
    color = np.full(touch.shape[1], -1, dtype=np.int64)
    # one pass over impulses (not over pairs): each takes the smallest color no neighbour holds
    for c in range(touch.shape[1]):
        taken = color[indices[indptr[c]:indptr[c + 1]]]
        taken = unique(taken[taken >= 0])
        gap = np.flatnonzero(taken != np.arange(taken.size))
        color[c] = int(gap[0]) if gap.size else int(taken.size)
    return color
