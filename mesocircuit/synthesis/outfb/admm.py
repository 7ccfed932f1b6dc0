"""The output-feedback QP (conventions section 9) at scale: consensus ADMM between a column copy and a row
copy of the four maps (Wang, Matni & Doyle, "Separable and localized system level synthesis", TAC 2018),
each step a set of small local problems factored once, batched over classes of identical local problems.

The column step owns the equations that separate by columns (R(k+1) = A R(k) + B M(k) per column of
[R; M], N(k+1) = A N(k) + B L(k) per column of [N; L], R(1) = I) and the H2 objective (it separates by
columns for any Q, R_u); the row step owns the equations that separate by rows (R(k+1) = R(k) A + N(k) C
per row of [R N], M(k+1) = M(k) A + L(k) C per row of [M L], R(1) = I). In variables scaled to unit
cost weight the iteration is Douglas-Rachford (= ADMM with the scaled dual):

    x = argmin_{column constraints} z'Hz + rho/2 |z - s|^2      (per column, one affine map of s)
    y = projection of 2x - s onto the row constraints           (per row, one affine map)
    s <- s + y - x

accelerated by Anderson mixing (the map is affine, so this is a Krylov-like acceleration of the same
fixed point). Local problems whose data (sizes, scaled coefficients, weights, right-hand sides in
the local order) are bit-for-bit equal share one factorization: on a homogeneous ring a few
classes serve every column and row; a jittered plant gets one class per unit and is batched instead.
Everything is linear in the number of local problems.

Stopping, and why jittered plants used to stall. The cost weights span eight decades (sigma_w^2 Q = 1
on R, sigma_v^2 Q = 1e-2 on N, R_u = 1e-6 on M, sigma_v^2 R_u = 1e-8 on L on the paper's ring) against
one rho = 2. In the directions where only those tiny weights pin the optimum (the late-horizon entries
of L, M, N, which the truncated problem's equations barely constrain) Douglas-Rachford contracts by
1 - O(w / rho) per iteration: a power iteration on the jittered ring(100) finds its slowest mode there,
at 0.999 per iteration, growing with k like the plant's modes. A homogeneous ring has a handful of
such modes (its iterates keep the ring's symmetry), which Anderson(20) removes in about 100
iterations; a jittered one has one per local problem, a cluster Anderson's 20 vectors cannot resolve,
so the residual crawls from 1e-7 to 1e-10 over thousands of iterations (2392 at n = 1000) and a stall
window of 400 could end the run unconverged. Those modes hardly move the cost: at a residual of 4e-7
the cost already equals the exact path's to 3e-10 relative. Scaling the metric by the weights
(rho per entry ~ its weight) or by the plant's growth in k, a smaller or larger rho, and
over-relaxation were each measured and each made the tail worse. So the iteration stops at
ADMM_TOL = 1e-8 relative (STOPPING_RULE), the accuracy the issue's 1e-6 target needs with margin:
measured on jittered rings, the cost then equals the exact path's to <= 1e-12 relative, the maps to
~1e-6 of their scale and the row equations hold to the same 1e-8 (the column copy satisfies its own
exactly). Both steps' maps are symmetric (x = scale U'U s + g), so one factor U is stored per local
problem, and the setup factors them in chunks of bounded memory: half the memory it took before, which
is what lets the jittered ring(10^4), one factorization per local problem, fit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from mesocircuit.synthesis.outfb.admm_local import build_step

__all__ = ["ADMMReport", "solve_admm", "STOPPING_RULE", "ADMM_TOL"]

# the default tolerance of both residuals (relative, see STOPPING_RULE): enough for the cost to equal the
# exact path's to 1e-6 relative with a margin of 1e4 and more (module docstring)
ADMM_TOL = 1e-8
STOPPING_RULE = ("stop when the primal residual max|x - y| (the column and the row copy of the maps' "
                 "entries) and the dual residual rho max|y - y_prev| are both <= tol times max(1, max|y|) "
                 f"(tol {ADMM_TOL:g} unless asked otherwise)")

# stop when the primal residual has not halved in this many iterations
_STALL = 400
_METRIC = 0.0
# Anderson keeps 2 * memory vectors of the unknowns' size: at most this many bytes
_ANDERSON_BYTES = 11 * 10**8


@dataclass(frozen=True)
class ADMMReport:
    """How the ADMM converged: iterations, final primal / dual residuals (relative, see STOPPING_RULE),
    rho, the number of local problems and of classes per step, setup / iteration times, and the primal
    residual history (one entry per iteration)."""

    iterations: int
    primal_residual: float
    dual_residual: float
    converged: bool
    rho: float
    tol: float
    units: dict
    classes: dict
    setup_time: float
    iterate_time: float
    anderson_memory: int
    history: tuple = field(default=(), repr=False)
    stopping_rule: str = STOPPING_RULE

    def summary(self, timings: bool = False) -> str:
        """What the ADMM did and reached, the same for the same problem (it goes into the report JSON's
        notes); `timings` adds the wall times of its setup and iterations (for a message)."""
        units = ", ".join(f"{k} {self.units[k]} local problems in {self.classes[k]} classes" for k in self.units)
        state = "converged" if self.converged else "NOT converged"
        return (f"ADMM {state} in {self.iterations} iterations (rho = {self.rho:g}, Anderson memory "
                f"{self.anderson_memory}): primal residual {self.primal_residual:.2g}, dual residual "
                f"{self.dual_residual:.2g} (tol {self.tol:g}); {units}"
                + (f"; setup {self.setup_time:.2f} s, iterations {self.iterate_time:.2f} s" if timings else ""))


# ------------------------------------------------------------------ the iteration

def _split(qp, D):
    """Unit ids of every variable in the column and the row step, and each step's equations."""
    fam = qp.var_family.astype(np.int64)
    # column step: [R; M] column j (families 0, 2), [N; L] column q (1, 3)
    col_key = np.where((fam == 0) | (fam == 2), 0, 1) * (int(qp.var_col.max(initial=0)) + 1) + qp.var_col
    row_key = np.where((fam == 0) | (fam == 1), 0, 1) * (int(qp.var_row.max(initial=0)) + 1) + qp.var_row
    col_unit = np.unique(col_key, return_inverse=True)[1].ravel()
    row_unit = np.unique(row_key, return_inverse=True)[1].ravel()
    Cs = sp.csr_array(qp.C @ sp.diags_array(D))
    row_max = np.zeros(Cs.shape[0])
    np.maximum.at(row_max, np.repeat(np.arange(Cs.shape[0]), np.diff(Cs.indptr)), np.abs(Cs.data))
    Es = 1.0 / np.where(row_max > 0, row_max, 1.0)
    Cs = sp.csr_array(sp.diags_array(Es) @ Cs)
    bs = Es * qp.b
    col_eq = np.flatnonzero(np.isin(qp.eq_family, (0, 1, 4)))
    row_eq = np.flatnonzero(np.isin(qp.eq_family, (2, 3, 4)))
    return col_unit, row_unit, (Cs[col_eq], bs[col_eq]), (Cs[row_eq], bs[row_eq])


def solve_admm(qp, tol: float = ADMM_TOL, max_iter: int = 5000, rho: float = 2.0, memory: int = 20,
               shared_only: bool = False, monitor=None, progress=None):
    """minimize z'Hz s.t. C z = b (an assembled `QPData`) by consensus ADMM over column-wise and row-wise
    local problems (module docstring), with one BLAS thread (the local matrices are small: a threaded
    BLAS on a shared machine is many times slower on them). Returns (z, ADMMReport). Raises
    LocalInfeasible when a local problem's own equations are inconsistent; a run that does not
    converge returns converged=False. `shared_only`: raise NoSharing before any factorization when most
    local problems differ (on jittered plants each local problem has its own factorization and the
    iteration needs more steps: "auto" prefers the exact path where that fits). `monitor(it, z)`: called
    with every iteration's column copy (benchmarks trace the cost with it). `progress` (a
    mesocircuit.core.progress.Progress): told the iterations done, the primal residual and the iterations left
    at the residual's rate over the last PROGRESS_WINDOW iterations."""
    from mesocircuit.core.threads import one_blas_thread

    with one_blas_thread():
        return _solve_admm(qp, tol, max_iter, rho, memory, shared_only, monitor, progress)


# the iterations left are estimated from the primal residual's geometric rate over this many iterations
PROGRESS_WINDOW = 20


def _iterations_left(history: list, tol: float) -> float | None:
    """At the rate r of the last PROGRESS_WINDOW iterations, log(tol / residual) / log(r) more (None: no rate)."""
    if len(history) <= PROGRESS_WINDOW or history[-1] <= tol:
        return None if history and history[-1] > tol else 0.0
    old, now = history[-1 - PROGRESS_WINDOW], history[-1]
    if not (0 < now < old):
        return None
    rate = (now / old) ** (1.0 / PROGRESS_WINDOW)
    return math.log(tol / now) / math.log(rate)


def _solve_admm(qp, tol, max_iter, rho, memory, shared_only, monitor=None, progress=None):
    t0 = time.perf_counter()
    w = qp.H.diagonal()
    D = np.where(w > 0, np.where(w > 0, w, 1.0) ** (-0.5 * _METRIC), 1.0)
    col_unit, row_unit, (Ec, ec), (Er, er) = _split(qp, D)
    Hs = sp.coo_array(sp.diags_array(D) @ qp.H @ sp.diags_array(D))
    col = build_step(col_unit, Ec, ec, Hs, rho, shared_only)
    del Hs
    row = build_step(row_unit, Er, er, None, rho, shared_only)
    del Ec, Er
    setup = time.perf_counter() - t0

    t1 = time.perf_counter()
    n = qp.n_vars
    memory = int(max(0, min(memory, _ANDERSON_BYTES // max(1, 16 * n))))
    s = np.zeros(n)
    Dy_prev = None
    unit_metric = bool(np.all(D == 1.0))           # _METRIC = 0: no scaling to apply every iteration
    # Anderson differences: F_buf[j] = f - f_old, SF_buf[j] = (s - s_old) + (f - f_old) (the update only ever
    # uses their sum), so an iteration reads each buffer once (they are 2 * memory vectors of n: at 10^4
    # nodes the buffers, not the local products, are most of an iteration's memory traffic)
    SF_buf, F_buf = np.empty((max(memory, 1), n)), np.empty((max(memory, 1), n))
    gram = np.zeros((max(memory, 1), max(memory, 1)))
    count = head = 0
    s_old = f_old = None
    history = []
    primal = dual = np.inf
    converged = False
    it = 0
    best, best_it, ref = (np.inf, None, None), 0, np.inf
    for it in range(1, max_iter + 1):
        x = col.apply(s)
        y = row.apply(2.0 * x - s)
        f = y - x                                   # fixed-point residual of s -> s + y - x
        Dy, Df = (y, f) if unit_metric else (D * y, D * f)
        scale = max(1.0, float(np.abs(Dy).max(initial=0.0)))
        primal = float(np.abs(Df).max(initial=0.0)) / scale
        dual = rho * float(np.abs(Dy - Dy_prev).max(initial=0.0)) / scale if Dy_prev is not None else np.inf
        history.append(primal)
        if monitor is not None:
            monitor(it, D * x)
        if progress is not None:
            progress.update(it, left=_iterations_left(history, tol), detail=f"primal residual {primal:.1e} "
                                                                            f"(stops at {tol:g})")
        if primal < 0.5 * ref:
            best_it, ref = it, primal
        if primal < best[0]:
            best = (primal, x, y)
        if primal <= tol and dual <= tol:
            converged = True
            break
        Dy_prev = Dy
        g_s = s + f
        if memory > 0 and s_old is not None:
            j = head
            np.subtract(f, f_old, out=F_buf[j])
            np.subtract(s, s_old, out=SF_buf[j])
            SF_buf[j] += F_buf[j]
            count = min(count + 1, memory)
            head = (head + 1) % memory
        s_old, f_old = s, f
        if count:                                  # row j was written this iteration
            # the new Gram row and the right-hand side from one pass over F_buf
            prods = F_buf[:count] @ np.stack((f, F_buf[j]), axis=1)
            rhs = prods[:, 0]
            gram[j, :count] = prods[:, 1]
            gram[:count, j] = prods[:, 1]
            Gm = gram[:count, :count]
            reg = 1e-12 * np.trace(Gm) + 1e-300
            try:
                gamma = np.linalg.solve(Gm + reg * np.eye(count), rhs)
            except np.linalg.LinAlgError:
                gamma = np.linalg.lstsq(Gm, rhs, rcond=None)[0]
            s = g_s - gamma @ SF_buf[:count]
        else:
            s = g_s
        if it - best_it >= _STALL:
            break                                  # no progress: inconsistent equations, or round-off
        if it % 50 == 0 and len(history) > 100 and history[-1] > 0.9 * history[-50] and count:
            count = head = 0                       # stalled acceleration: restart the memory
    if not converged:
        primal, x, y = best[0], best[1], best[2]
    iterate = time.perf_counter() - t1
    z = D * x
    report = ADMMReport(iterations=it, primal_residual=primal, dual_residual=dual, converged=converged, rho=rho,
                        tol=tol, units={"column": col.n_units, "row": row.n_units},
                        classes={"column": col.n_classes, "row": row.n_classes}, setup_time=setup,
                        iterate_time=iterate, anderson_memory=memory, history=tuple(history))
    return z, report
