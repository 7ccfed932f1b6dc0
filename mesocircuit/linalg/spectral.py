"""The spectral radius of a sparse matrix at any size, with a rigorous bracket.

`spectral_radius_of` finds rho of a sparse matrix at any size: dense eigenvalues when small; else per
strongly connected block of the sparsity pattern (the matrix is block triangular in that order, so
the blocks' eigenvalues are exactly its eigenvalues), dense for small blocks and, for large ones, a
rigorous bracket lower <= rho <= upper from Gelfand's formula (||D^k||^(1/k) with k = 1, 2, 4, ...,
by repeated squaring of the sparse block) and the trace bound (|tr D^k| / n)^(1/k), with an ARPACK
estimate inside the bracket when it is not already tight; the ARPACK eigenpair's residual ||D v - lambda v||
is checked a posteriori, and the value counts as exact only when the rigorous upper bound confirms that no
larger eigenvalue exists. Which method ran is stated in `note`. Dense eigenvalues carry a sensitivity
bracket (`dense_radius`); `periodic_radius` reduces a p-cyclic block exactly to its p-th power.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["SpectralRadius", "spectral_radius_of", "dense_radius", "periodic_radius", "DENSE_LIMIT"]

# matrices (or strongly connected blocks) up to this size get dense eigenvalues
DENSE_LIMIT = 400
# repeated squaring stops when a power holds more entries than this (or this many per row)
POWER_NNZ_LIMIT = 4_000_000
POWER_ROW_LIMIT = 600
MAX_SQUARINGS = 10            # k up to 2^10
# the Gelfand sequence counts as converged when doubling k moves it by less than this (relative)
SETTLED = 1e-6
# ARPACK refines a loose bracket up to this block size (above it restarts cost seconds each)
ARPACK_LIMIT = 20_000
# a bracket this tight (relative) is reported as the value without ARPACK
TIGHT = 1e-9
# an ARPACK eigenpair counts as an eigenvalue when ||D v - lambda v|| <= this * ||D|| ||v|| (a posteriori),
# and as the radius when the rigorous upper bound is within CONFIRMED (relative) of it
ARPACK_RESIDUAL = 1e-9
CONFIRMED = 1e-9
# floating-point products are not exact: widen the bracket by this relative amount per squaring
_ROUNDING = 1e-12
# dense eigenvalues are recomputed with the entries moved by this (relative, about 4 unit round-offs) ...
PERTURBATION = 2.0 ** -50
# ... and count as exact when the radius moves by at most this (relative) times SENSITIVITY_MARGIN; else
# the bracket is SENSITIVITY_MARGIN times the move either side
SENSITIVE = 1e-8
SENSITIVITY_MARGIN = 4.0


@dataclass(frozen=True)
class SpectralRadius:
    """rho of one matrix: best `value`, a bracket `lower` <= rho <= `upper`, `exact` when the value
    is a computed eigenvalue (dense) or the bracket is tight, and `note` naming the method."""

    value: float
    lower: float
    upper: float
    exact: bool
    note: str

    def root(self, T: int) -> "SpectralRadius":
        """rho^(1/T), bracket and all (the implementation's radius from rho(Delta_T))."""
        return SpectralRadius(self.value ** (1.0 / T), self.lower ** (1.0 / T), self.upper ** (1.0 / T),
                              self.exact, self.note)


def periodic_radius(mat, dense_limit: int | None = None) -> SpectralRadius:
    """rho(mat) per strongly connected block, each reduced by its period p (the gcd of its cycle
    lengths, from breadth-first levels: p = gcd over its edges a -> b of level(a) + 1 - level(b)): the
    block is then p-cyclic, its p-th power is block diagonal over the p classes with the same nonzero
    eigenvalues on each, so rho = rho(class-0 block of mat^p)^(1/p), exactly; what remains goes to
    spectral_radius_of. Never forms the nilpotent-looking companion's dense eigenvalues when a period
    exists (their round-off shows as |lambda| ~ 1e-16^(1/p))."""
    from scipy.sparse.csgraph import connected_components, dijkstra

    mat = sp.csr_array(mat, dtype=float)
    mat.eliminate_zeros()
    N = mat.shape[0]
    if mat.nnz == 0:
        return SpectralRadius(0.0, 0.0, 0.0, True, "exact: nilpotent (no cycle)")
    n_blocks, label = connected_components(mat, directed=True, connection="strong")
    sizes = np.bincount(label, minlength=n_blocks)
    diag = np.abs(mat.diagonal())
    best = float(diag[sizes[label] == 1].max(initial=0.0))
    lower = upper = best
    exact = True
    periods = []
    order = np.argsort(label, kind="stable")
    starts = np.r_[0, np.cumsum(sizes)]
    for b in np.flatnonzero(sizes > 1):
        members = order[starts[b]:starts[b + 1]]
        block = sp.csr_array(mat[members][:, members])
        pattern = sp.csr_array((np.ones(block.nnz), block.indices, block.indptr), shape=block.shape)
        level = dijkstra(pattern, indices=0, unweighted=True).astype(np.int64)
        coo = block.tocoo()
        p = int(np.gcd.reduce(np.abs(level[coo.row] + 1 - level[coo.col])))
        if p > 1:
            cls0 = np.flatnonzero(level % p == 0)
            X = sp.csr_array(block[cls0])
            for _ in range(p - 1):
                X = sp.csr_array(X @ block)
            r = spectral_radius_of(X[:, cls0], "", dense_limit).root(p)
            periods.append(p)
        else:
            r = spectral_radius_of(block, "", dense_limit)
        best, lower, upper = max(best, r.value), max(lower, r.lower), max(upper, r.upper)
        exact = exact and r.exact
    how = f"{N} x {N} in {n_blocks} strongly connected block(s)"
    if periods:
        how += f", {len(periods)} reduced by their period (up to {max(periods)})"
    return SpectralRadius(best, lower, upper, exact, how)


def spectral_radius_of(matrix, name: str = "the matrix", dense_limit: int | None = None) -> SpectralRadius:
    """rho(matrix) with the method the size calls for (see the module docstring): dense eigenvalues of
    every strongly connected block up to `dense_limit` rows (default DENSE_LIMIT), a bracket above."""
    dense_limit = DENSE_LIMIT if dense_limit is None else dense_limit
    mat = sp.csr_array(matrix, dtype=float)
    mat.eliminate_zeros()
    n = mat.shape[0]
    if mat.nnz == 0:
        return SpectralRadius(0.0, 0.0, 0.0, True, f"exact: {name} = 0")
    if n <= dense_limit:
        return dense_radius(mat.toarray(), f"{name} ({n} x {n})")
    from scipy.sparse.csgraph import connected_components

    n_blocks, label = connected_components(mat, directed=True, connection="strong")
    sizes = np.bincount(label, minlength=n_blocks)
    # blocks of one vertex: their eigenvalue is the diagonal entry
    diag = np.abs(mat.diagonal())
    single = sizes[label] == 1
    best = float(diag[single].max(initial=0.0))
    lower = upper = best
    exact = True
    order = np.argsort(label, kind="stable")
    starts = np.r_[0, np.cumsum(sizes)]
    big = np.flatnonzero(sizes > 1)
    large = []
    for b in big:
        members = order[starts[b]:starts[b + 1]]
        block = mat[members][:, members]
        if members.size <= dense_limit:
            r = dense_radius(block.toarray(), "")
        else:
            r = _bracket(sp.csr_array(block))
            large.append((members.size, r.note))
        best, lower, upper = max(best, r.value), max(lower, r.lower), max(upper, r.upper)
        exact = exact and r.exact
    if n_blocks == 1:
        what = f"{name} ({n} x {n}, one strongly connected block)"
    else:
        what = (f"{name} ({n} x {n}) split exactly into {n_blocks} strongly connected blocks "
                f"(largest {int(sizes.max())})")
    if large:
        how = "; ".join(sorted({note for _, note in large}))
        note = f"{what}; {'blocks up to ' + str(dense_limit) + ' dense; ' if big.size > len(large) else ''}{how}"
    else:
        note = f"{what}: dense eigenvalues per block"
    return SpectralRadius(best, lower, upper, exact, note)


def dense_radius(dense: np.ndarray, what: str) -> SpectralRadius:
    """Dense eigenvalues, with the digits they can be trusted to: the radius is recomputed once with every
    nonzero entry moved by PERTURBATION (relative, signs fixed by a seeded generator), the size of the
    round-off the entries already carry. A well-conditioned radius moves by round-off and is exact; a
    near-defective one (a loop near nilpotency: Jordan-like blocks move as PERTURBATION^(1/k)) moves in its
    leading digits, and is reported as a bracket SENSITIVITY_MARGIN times that move wide, not exact."""
    from threadpoolctl import threadpool_limits

    # one BLAS thread: the same bits whatever thread pool the caller's process has set up
    with threadpool_limits(1):
        rho = float(np.abs(np.linalg.eigvals(dense)).max(initial=0.0))
        if dense.size == 0 or rho == 0.0 and not np.any(dense):
            moved = rho
        else:
            signs = np.random.default_rng(len(dense)).choice((-1.0, 1.0), size=dense.shape)
            moved = float(np.abs(np.linalg.eigvals(dense * (1.0 + PERTURBATION * signs))).max(initial=0.0))
    label = f"dense eigenvalues of {what}" if what else "dense eigenvalues"
    spread = SENSITIVITY_MARGIN * abs(moved - rho)
    if spread <= SENSITIVE * max(rho, np.finfo(float).tiny):
        return SpectralRadius(rho, rho, rho, True, label)
    return SpectralRadius(rho, max(0.0, rho - spread), rho + spread, False,
                          f"{label}, ill-conditioned: a relative change of {PERTURBATION:.0e} in the entries moves "
                          f"the radius by {abs(moved - rho):.1g}, so it is known only to within {spread:.1g}")


def _bracket(block: sp.csr_array) -> SpectralRadius:
    """lower <= rho(block) <= upper from powers D^(2^j); ARPACK inside the bracket when it is loose."""
    n = block.shape[0]
    nonneg = bool(np.all(block.data >= 0))
    power = block.copy()
    log_scale = 0.0              # power = D^k / exp(log_scale)
    upper, lower = math.inf, 0.0
    previous = math.inf          # the Gelfand term at k / 2
    settled = False
    k = 1
    for step in range(MAX_SQUARINGS + 1):
        absp = abs(power)
        rows = np.asarray(absp.sum(axis=1)).ravel()
        cols = np.asarray(absp.sum(axis=0)).ravel()
        norm = min(rows.max(), cols.max())
        if norm == 0.0:                   # D^k = 0: nilpotent
            return SpectralRadius(0.0, 0.0, 0.0, True, f"nilpotent (D^{k} = 0)")
        widen = 1.0 + _ROUNDING * (step + 1) * max(1.0, math.log2(n))
        gelfand = math.exp((math.log(norm) + log_scale) / k) * widen
        settled = abs(previous - gelfand) <= SETTLED * gelfand
        previous = gelfand
        upper = min(upper, gelfand)
        trace = abs(float(power.diagonal().sum()))
        if trace > 0.0:
            lower = max(lower, math.exp((math.log(trace / n) + log_scale) / k) / widen)
        if nonneg:                        # Collatz-Wielandt: rho >= min row (column) sum
            least = max(rows.min(), cols.min())
            if least > 0.0:
                lower = max(lower, math.exp((math.log(least) + log_scale) / k) / widen)
        if upper - lower <= TIGHT * upper or settled:
            break
        if step == MAX_SQUARINGS or power.nnz > POWER_NNZ_LIMIT // 4 or power.nnz > POWER_ROW_LIMIT * n / 4:
            break
        # normalize before squaring so that tiny (or huge) radii neither underflow nor overflow
        log_scale += math.log(norm)
        power = sp.csr_array(power / norm)
        power = sp.csr_array(power @ power)
        power.eliminate_zeros()
        log_scale *= 2.0
        k *= 2
    lower = min(lower, upper)
    how = f"bracket from ||D^k||^(1/k) and |tr D^k| / n (k up to {k})"
    if upper - lower <= TIGHT * upper:
        return SpectralRadius(upper, lower, upper, True, how + ", tight")
    if settled:
        return SpectralRadius(upper, lower, upper, False,
                              how + f"; value = upper bound (||D^k||^(1/k) settled to {SETTLED:g})")
    found = _arpack(block) if n <= ARPACK_LIMIT else None
    if found is None or not lower <= found[0] <= upper:
        return SpectralRadius(upper, lower, upper, False, how + "; value = upper bound")
    estimate, residual = found
    checked = residual <= ARPACK_RESIDUAL
    if checked and upper <= estimate * (1.0 + CONFIRMED):
        # an eigenvalue (a posteriori: ||D v - lambda v|| small), and the rigorous upper bound leaves no room
        return SpectralRadius(estimate, estimate, upper, True, how + f"; exact: ARPACK eigenvalue (residual "
                              f"{residual:.1g} relative) confirmed the largest by the upper bound")
    what = (f"an eigenvalue (residual {residual:.1g} relative), not proven the largest" if checked else
            f"ARPACK's residual {residual:.1g} is above {ARPACK_RESIDUAL:g}, so not even proven an eigenvalue")
    return SpectralRadius(estimate, lower, upper, False, how + f"; value from ARPACK: {what}")


def _arpack(block: sp.csr_array) -> tuple[float, float] | None:
    """(|lambda| of the largest-magnitude eigenvalue ARPACK found, its relative residual ||D v - lambda v||
    / (||D|| ||v||), ||D|| bounded above by sqrt(||D||_1 ||D||_inf)), or None when ARPACK failed."""
    from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, eigs
    from threadpoolctl import threadpool_limits

    n = block.shape[0]
    # bounded work (about 10^7 vector entries touched): the bracket already gives the verdict
    maxiter = int(max(20, min(2000, 5e6 / n)))
    try:
        with threadpool_limits(1):   # the same bits whatever thread pool the process has
            vals, vecs = eigs(block, k=min(6, n - 2), which="LM", return_eigenvectors=True, maxiter=maxiter,
                              tol=1e-10, v0=np.random.default_rng(0).standard_normal(n))  # deterministic start
    except ArpackNoConvergence as exc:
        vals, vecs = exc.eigenvalues, exc.eigenvectors
    except ArpackError:
        return None
    if not len(vals):
        return None
    i = int(np.argmax(np.abs(vals)))
    v = vecs[:, i]
    a = abs(block)
    norm = math.sqrt(float(a.sum(axis=0).max()) * float(a.sum(axis=1).max()))
    residual = float(np.linalg.norm(block @ v - vals[i] * v) / (norm * np.linalg.norm(v))) if norm > 0 else 0.0
    return float(abs(vals[i])), residual
