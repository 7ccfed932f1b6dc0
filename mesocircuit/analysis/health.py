"""Health of the implemented closed loop (conventions section 7).

`numerical_health(graph)` is the loop the graph implements, always from the gains it kept (each
realization's read-back, mesocircuit/realizations/); `implementation_health(maps)` is the designed
loop, from the maps. SLS (a loop closing as x = R psi, u = M psi): with the kept gains R~, M~
(R~(1) = I structural) the loop is psi = (I + sum_k D_k z^-k)^-1 w with
D_k = R~(k+1) - A R~(k) - B M~(k), k = 1..T (R~(T+1) = 0, so D_T = -(A R~(T) + B M~(T)) = -Delta_T);
its poles are the roots of det(z^T I + sum_k D_k z^(T-k)). When only D_T is nonzero (every gain kept,
or the dropped ones cancel) they are the T-th roots of the eigenvalues of Delta_T and the radius is
rho(Delta_T)^(1/T) (exactly 0 for FIR, where Delta_T = 0). Otherwise (gains dropped: R~, M~ violate
feasibility) the radius is that of the sparse block companion over psi's history, built only from
the nonzero D_k: column j keeps psi_j back to its largest lag read, and each strongly connected block
with period p (every cycle a multiple of p steps: p = T for the Delta_T-only case) is reduced exactly
to the p-th power on one cyclic class, rho = rho(class block)^(1/p). Entries of D_k at the round-off
of the terms forming them count as zero (they are the design's own floating-point feasibility).
LQR: rho(A + B K). M-Design (u = M w never feeds the state back): the plant's own rho(A).

`spectral_radius_of` finds rho of a sparse matrix at any size: dense eigenvalues when small; else per
strongly connected block of the sparsity pattern (the matrix is block triangular in that order, so
the blocks' eigenvalues are exactly its eigenvalues), dense for small blocks and, for large ones, a
rigorous bracket lower <= rho <= upper from Gelfand's formula (||D^k||^(1/k) with k = 1, 2, 4, ...,
by repeated squaring of the sparse block) and the trace bound (|tr D^k| / n)^(1/k), with an ARPACK
estimate inside the bracket when it is not already tight; the ARPACK eigenpair's residual ||D v - lambda v||
is checked a posteriori, and the value counts as exact only when the rigorous upper bound confirms that no
larger eigenvalue exists. Which method ran is stated in `note`.

Large loops of shift-invariant plants (the ring and torus families, actuated every g-th node): when the
kept D_k (or Delta_T) are block-circulant under the plant's node translation, checked on the D_k themselves,
the radius is exact through one small dense companion per Fourier mode (analysis/health_modes.py); when the
gains break the symmetry the note says so and the bracket above is reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.analysis.display import health_html, health_repr
from mesocircuit.analysis.structure import check_maps
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.core.methods import Method

__all__ = ["HealthReport", "SpectralRadius", "implementation_health", "numerical_health",
           "spectral_radius_of", "companion_radius_of", "feasibility_defects", "DENSE_LIMIT", "RESIDUAL_NORM",
           "lqr_health", "open_loop_health", "psi_loop_health", "radius_text"]

# matrices (or strongly connected blocks) up to this size get dense eigenvalues
DENSE_LIMIT = 400
# a block companion's dense eigenvalues up to this size (about 1 s on one thread at 1500): its bracket
# is loose (the shift's unit entries), and a small output-feedback loop's companion is already 410
COMPANION_DENSE_LIMIT = 1500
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
# solve large block-circulant loops through their Fourier modes (analysis/health_modes.py); off only to test
# the bracket that non-symmetric loops get
FOURIER_MODES = True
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
# what HealthReport.warning suggests for an unstable truncated SLS loop when nothing was re-solved to check it
UNCHECKED_HINT = ("; lengthen the horizon, widen the locality or use fir (not checked here: compile the spec for "
                  "remedies re-solved and checked)")
# the norm in which ||Delta_T|| is reported (report and JSON say so)
RESIDUAL_NORM = "frobenius"
# an entry of D_k within this many unit round-offs of the terms forming it (|R(k+1)| + |A| |R(k)| +
# |B| |M(k)|, per entry, times the number of products summed) is floating-point zero
ROUNDOFF_UNITS = 4.0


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


@dataclass(frozen=True)
class HealthReport:
    method: str | None                # None: the graph does not record it
    truncated: bool | None            # None: unknown (no method or no fir flag recorded)
    residual_norm: float | None       # ||Delta_T|| in RESIDUAL_NORM (None for LQR / M-Design)
    delta_radius: float | None        # rho(Delta_T) (SLS only)
    spectral_radius: float | None     # of the implemented closed loop
    bounds: tuple                     # (lower, upper) on spectral_radius
    exact: bool
    stable: bool | None
    note: str
    residual_norm_kind: str = RESIDUAL_NORM

    def __repr__(self) -> str:  # one line, for notebooks and logs (analysis/display.py)
        return health_repr(self)

    def _repr_html_(self) -> str:
        return health_html(self)

    @property
    def warning(self) -> str | None:
        if self.stable is False and self.method == Method.MDESIGN:
            return (f"the M-Design realization u = M w is not internally stable (spectral radius "
                    f"{self.spectral_radius:.4f} >= 1): it feeds sensed disturbances forward and never the "
                    f"state back, so the plant's unstable modes grow from any model error; use method sls")
        if self.stable is False and self.method == Method.LQR:
            return (f"the LQR closed loop A + BK is NOT stable (spectral radius {self.spectral_radius:.4f} >= 1)")
        if self.stable is False and self.delta_radius is None:   # a loop that is not the psi form (plant model)
            return (f"the implemented closed loop is NOT internally stable (spectral radius "
                    f"{self.spectral_radius:.4f} >= 1): this realization's loop keeps the plant's own modes, "
                    f"so it is internally stable only when the plant is; use realization patch, wires or broadcast")
        if self.stable is False:
            norm = "" if self.residual_norm is None else f" (||Delta_T||_F = {self.residual_norm:.3g})"
            return (f"the implemented closed loop is NOT internally stable (spectral radius "
                    f"{self.spectral_radius:.4f} >= 1, rho(Delta_T) = {self.delta_radius:.3g}): the truncation "
                    f"residual Delta_T = A R(T) + B M(T){norm} feeds back{UNCHECKED_HINT}")
        if self.stable is None and self.spectral_radius is not None:
            return (f"internal stability is undecided: the spectral radius lies in [{self.bounds[0]:.4f}, "
                    f"{self.bounds[1]:.4f}], which contains 1; check a smaller instance of the same design")
        return None

    @property
    def finding(self) -> str | None:
        """The warning's statement of fact, without the unchecked hint of what to change (the reports replace
        it by remedies that were re-solved and checked: experiments/stability.py)."""
        warning = self.warning
        return None if warning is None else warning.replace(UNCHECKED_HINT, "")

    def to_dict(self) -> dict:
        return {"method": self.method, "truncated": self.truncated, "residual_norm": self.residual_norm,
                "residual_norm_kind": self.residual_norm_kind, "delta_radius": self.delta_radius,
                "spectral_radius": self.spectral_radius, "lower": self.bounds[0], "upper": self.bounds[1],
                "exact": self.exact, "stable": self.stable, "note": self.note}


def implementation_health(maps) -> HealthReport:
    """Health of the loop that runs the compiled controller of `maps` (a ClosedLoopMaps)."""
    method = maps.method
    plant = maps.plant
    if method == Method.LQR:
        rho = _dense_radius(plant.dense_A() + plant.dense_B() @ maps.K, "A + BK")
        return _report(method, False, None, None, rho)
    if method == Method.MDESIGN:
        rho = spectral_radius_of(plant.A, "A (the plant: M-Design feeds no state back)")
        return _report(method, not maps.problem.fir, None, None, rho)
    if getattr(maps, "off_recursion", False):   # approximate localization, refinement: every D_k, not only D_T
        from mesocircuit.synthesis.approx_local import implemented_delta_loop

        tail = 0.0 if maps.residual is None else spectral_radius_of(maps.residual).value
        return _report(method, not maps.problem.fir, maps.residual_norm, tail, implemented_delta_loop(
            plant, maps.R, maps.M)[1])
    if maps.problem.fir or maps.residual is None:
        return _report(method, False, 0.0, 0.0, _ZERO)
    return _delta_report(method, float(maps.residual_norm), maps.residual, maps.horizon, "", plant)


_ZERO = SpectralRadius(0.0, 0.0, 0.0, True, "exact: FIR, Delta_T = 0, so every pole is at 0")


def _delta_report(method, residual_norm, delta_matrix, T: int, where: str, plant=None) -> HealthReport:
    delta = spectral_radius_of(delta_matrix, "Delta_T" + where)
    if not delta.exact and plant is not None and FOURIER_MODES:
        delta = _modal_delta(delta, delta_matrix, plant, where)
    root = delta.root(T)
    root = SpectralRadius(root.value, root.lower, root.upper, root.exact, f"rho(Delta_T)^(1/{T}); {delta.note}")
    return _report(method, True, residual_norm, delta.value, root)


def _modal_delta(delta: SpectralRadius, delta_matrix, plant, where: str) -> SpectralRadius:
    """rho(Delta_T) exactly through the Fourier modes of the plant's node translation when Delta_T is
    block-circulant under it (analysis/health_modes.py); else `delta`, its note saying why."""
    from mesocircuit.linalg.fourier_modes import modal_companion_radius

    modal = modal_companion_radius([sp.csr_array(delta_matrix)], plant)
    if modal.radius is None:
        return SpectralRadius(delta.value, delta.lower, delta.upper, False, f"{delta.note}; {modal.reason}")
    n = delta_matrix.shape[0]
    return SpectralRadius(modal.radius, modal.radius, modal.radius, True,
                          f"Delta_T{where} ({n} x {n}) {modal.note.replace('D_k', 'Delta_T')}")


def numerical_health(graph: SignalGraph, maps=None) -> HealthReport:
    """The numerical health of the loop a compiled graph implements: spectral radius and stability.

    Always computed from the gains the graph holds (read back by the realization it records)
    with the plant's A and B, so it describes what was compiled, dropped gains included. For a
    truncated SLS design it also reports the residual Delta = A R(T) + B M(T) and its spectral
    radius.

    Parameters
    ----------
    graph : SignalGraph
        A compiled graph with its plant (``CompiledController.graph``).
    maps : ClosedLoopMaps, optional
        When given, only checked to belong to the graph.

    Returns
    -------
    HealthReport
        ``spectral_radius`` (with ``bounds`` and ``exact``), ``stable``, ``truncated``,
        ``residual_norm``, ``delta_radius``, a ``note`` and a ``warning`` (None when healthy);
        NaN radius when the graph records no method, horizon or plant matrices.

    Raises
    ------
    TypeError
        `graph` is not a SignalGraph.
    InputError
        `maps` whose method or sizes do not match the graph's.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> compiled = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> health = mc.numerical_health(compiled.graph)
    >>> health.stable, round(health.spectral_radius, 2), health.truncated
    (True, 0.6, True)
    """
    if not isinstance(graph, SignalGraph):
        raise TypeError(f"numerical_health needs a SignalGraph (from compile_maps), got {type(graph).__name__}")
    if maps is not None:
        check_maps(graph, maps, "numerical_health")
    method = graph.method
    plant = graph.plant
    fir = graph.provenance.fir
    horizon_unknown = method == Method.SLS and (fir is None or graph.provenance.horizon is None)
    if method is None or not plant.has_matrices or horizon_unknown:
        nothing = SpectralRadius(math.nan, 0.0, math.inf, False, "not computed: the graph records no method, "
                                 "horizon or fir flag, or no plant matrices A, B")
        truncated = False if method == Method.LQR else (None if method is None or fir is None else not fir)
        return _report(method, truncated, None, None, nothing)
    from mesocircuit.realizations import realization_of_graph

    return realization_of_graph(graph, "numerical_health").health(graph)


def lqr_health(K, plant) -> HealthReport:
    """rho(A + B K) of a static gain K (from the graph)."""
    rho = _dense_radius((plant.A + plant.B @ sp.csr_array(K)).toarray(), "A + BK (gains from the graph)")
    return _report(Method.LQR.value, False, None, None, rho)


def open_loop_health(plant, method, truncated, what: str) -> HealthReport:
    """A loop that never feeds the state back: its radius is the plant's own rho(A)."""
    return _report(Method(method).value, truncated, None, None, spectral_radius_of(plant.A, f"A (the plant: {what})"))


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


def psi_loop_health(graph: SignalGraph, gains) -> HealthReport:
    """Health of an SLS graph's implemented loop from its kept gains (module docstring)."""
    plant = graph.plant
    T = int(graph.provenance.horizon)
    n, m = plant.n_states, plant.n_inputs
    A, B = plant.A, plant.B
    R = gains.elements(0, T + 1, n, n)
    M = gains.elements(1, T + 1, m, n)
    delta = sp.csr_array(A @ R[T] + B @ M[T])
    D = feasibility_defects(A, B, R, M, T)
    lower_k = [k for k in range(1, T) if D[k - 1].nnz]
    where = " (R(T), M(T) from the graph's gains)"
    norm = float(sp.linalg.norm(delta))
    if not lower_k:
        if D[T - 1].nnz == 0:   # every D_k is round-off: a finite response, every pole at 0
            return _report(Method.SLS.value, not graph.provenance.fir, norm, 0.0, _ZERO_GRAPH)
        return _delta_report(Method.SLS.value, norm, delta, T, where, plant)
    delta_rho = spectral_radius_of(delta, "Delta_T")
    rho = companion_radius_of(D, plant=plant)
    dropped = graph.provenance.gains_dropped
    why = (f"the kept gains violate feasibility at k = {_ks(lower_k)}"
           + (f" ({dropped} gains dropped by the tolerance)" if dropped else ""))
    rho = SpectralRadius(rho.value, rho.lower, rho.upper, rho.exact, f"{why}: {rho.note}")
    return _report(Method.SLS.value, not graph.provenance.fir, norm, delta_rho.value, rho)


_ZERO_GRAPH = SpectralRadius(0.0, 0.0, 0.0, True, "exact: the kept gains are feasible and Delta_T = 0 (to "
                             "round-off), so every pole is at 0")


def _ks(ks: list) -> str:
    return ", ".join(str(k) for k in ks[:6]) + (f", ... ({len(ks)} of them)" if len(ks) > 6 else "")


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
    modes of the plant's node translation when the D_k are block-circulant under it (analysis/health_modes.py,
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
        from mesocircuit.linalg.fourier_modes import modal_companion_radius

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


def _report(method, truncated, residual, delta_radius, rho: SpectralRadius) -> HealthReport:
    if math.isnan(rho.value):
        stable = None
    elif rho.upper < 1.0 - 1e-9:
        stable = True
    elif rho.lower >= 1.0 - 1e-9:
        stable = False
    else:
        stable = None
    return HealthReport(method=method, truncated=truncated, residual_norm=residual, delta_radius=delta_radius,
                        spectral_radius=None if math.isnan(rho.value) else float(rho.value), bounds=(float(rho.lower), float(rho.upper)),
                        exact=rho.exact, stable=stable, note=rho.note)


# ------------------------------------------------------------------ spectral radius of a sparse matrix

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
        return _dense_radius(mat.toarray(), f"{name} ({n} x {n})")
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
            r = _dense_radius(block.toarray(), "")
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


def _dense_radius(dense: np.ndarray, what: str) -> SpectralRadius:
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


def radius_text(value, lower=None, upper=None, exact=True) -> str:
    """A spectral radius printed with only the digits that are certain: 4 decimals when its bracket is that
    tight, else the bracket rounded outward ("<= upper" when it reaches 0); "n/a" when unknown. The one
    formatter of every command that prints a radius (compile, check, compare, ablate, output feedback)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    value = float(value)
    lower = value if lower is None else float(lower)
    upper = value if upper is None else float(upper)
    if exact or upper - lower <= 5e-5:
        return f"{value:.4f}"
    if value == upper:          # the value is the rigorous upper bound (the Gelfand bracket)
        return f"<= {value:.4f}"
    if not math.isfinite(upper):
        return f">= {math.floor(lower * 1e4) / 1e4:.4f}"
    up = f"{math.ceil(upper * 1e4) / 1e4:.4f}"
    if lower <= 5e-5:
        return f"<= {up}"
    return f"in [{math.floor(lower * 1e4) / 1e4:.4f}, {up}]"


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
