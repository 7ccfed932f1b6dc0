"""The numerical safe ranges of plant and problem data: what float64 synthesis can represent and solve.
Values outside them are refused as bad input (InputError, exit 2) naming the value and the range,
instead of ending as a spurious "infeasible", an overflow to inf or a raw NumPy warning.

Why these ranges (float64: largest number ~1.8e308, 16 significant digits):

- weights (every nonzero diagonal entry of Q and R_u, and no entry above) within [1e-12, 1e12]: the KKT system holds the weights
  (its Hessian) next to the constraint data, whose scale is 1 (R(1) = I, B's entries); the optimum
  depends only on their ratios, and within 1e+-12 a solve keeps significant digits (and the cost
  weight x response^2 stays far from overflow). 1e300 or a subnormal 1e-320 leaves nothing.
- plant entries: |A_ij|, |B_ij| <= 1e6 and the spectral radius <= 1e6 (a state may grow at most a
  million-fold per step): A enters the KKT system beside R_u (1e-6 by default) and I; beyond 1e6 its
  condition number passes 1/eps and the solve returns noise (measured: the ring with every node
  actuated solves at a = 1e6 and fails at a = 1e8). Every actuator must reach its states with
  some entry of magnitude >= 1e-12, else the inputs it needs (1/|B|) leave the range above.
- noise levels: sigma_w and sigma_v of output feedback (each nonzero one) within [1e-3, 1e3]: the cost
  weighs the maps by sigma^2, so sigma^2 stays within 1e+-6 of the unit constraint data, where the
  output-feedback solver's stopping rule keeps its digits (checked on the paper's ring, also with
  sigma_w = 1e-3 beside sigma_v = 1e3 and the reverse; sigma = 1e6, or both 1e-6, ended "infeasible",
  1e300 overflowed). The design depends only on sigma_v / sigma_w, so both can be rescaled together.
- cost coefficients: the L1 weight mu and approximate localization's rob_coeff (each nonzero one)
  within [1e-12, 1e9]: they weigh a second term against H2 in one Clarabel solve, which fails beyond
  (checked on the paper's ring: mu = 1e9 and rob_coeff = 1e15 solve, mu = 1e12 and rob_coeff = 1e18 fail).
- measurement entries: |C_ij| <= 1e6, and every sensor reads its states with some entry >= 1e-12, as
  for B's actuators (C enters the output-feedback recursion beside A).
- growth over the horizon: an unreachable unstable mode grows the response like rho^k, and the H2
  cost sums its squares; rho^T <= 1e150 keeps rho^(2T) x the weights x the states below 1e308.

Checks are vectorized over the stored entries (O(nnz)); the spectral radius is bounded by a matrix
norm first and computed only when that bound is not enough.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError

__all__ = ["WEIGHT_RANGE", "NOISE_RANGE", "COEFF_RANGE", "ENTRY_MAX", "ACTUATOR_MIN", "GROWTH_MAX",
           "check_weight", "check_noise", "check_coefficient", "check_entries", "check_sensor_entries",
           "check_radius_range", "growth_bound", "max_horizon_for", "check_growth", "WELL_SCALED", "scale_trouble"]

WEIGHT_RANGE = (1e-12, 1e12)
NOISE_RANGE = (1e-3, 1e3)
COEFF_RANGE = (1e-12, 1e9)
ENTRY_MAX = 1e6
ACTUATOR_MIN = 1e-12
GROWTH_MAX = 1e150
# inside the safe ranges, data is called well scaled (rescaling cannot help it) when A's entries, B's
# actuators and the growth bound over the horizon stay within this factor of 1, and the weights within
# WELL_WEIGHED of each other (the default R_u = 1e-6 beside Q = I is well weighed)
WELL_SCALED = 1e6
WELL_WEIGHED = 1e10


def _magnitudes(value) -> tuple[np.ndarray, np.ndarray]:
    """(|every entry|, |diagonal|) as floats, zeros and non-finite ones dropped (their own checks speak
    of those); empty when the value is no numeric array. A scalar or a 1-D list is a diagonal."""
    try:
        if sp.issparse(value):
            entries, diagonal = np.asarray(value.data, dtype=float), np.asarray(value.diagonal(), dtype=float)
        else:
            arr = np.asarray(value, dtype=float)
            entries = arr.ravel()
            diagonal = np.diagonal(arr) if arr.ndim == 2 else entries
    except (TypeError, ValueError, OverflowError):
        return np.zeros(0), np.zeros(0)
    keep = [np.abs(v)[(v != 0) & np.isfinite(v)] for v in (entries, diagonal)]
    return keep[0], keep[1]


def check_weight(name: str, value) -> None:
    """Refuse a weight (scalar, diagonal or matrix) with an entry above WEIGHT_RANGE or a nonzero diagonal
    entry below it (tiny off-diagonal entries, e.g. round-off of a symmetrization, are harmless). A zero
    diagonal entry is allowed: that state is not weighed."""
    low, high = WEIGHT_RANGE
    entries, diagonal = _magnitudes(value)
    large = float(entries.max()) if entries.size else 0.0
    small = float(diagonal.min()) if diagonal.size else low
    bad = large if large > high else small if small < low else None
    if bad is not None:
        entry = "" if np.ndim(value) == 0 and not sp.issparse(value) else "an entry "
        raise InputError(f"{name} has {entry}{bad:.3g}, outside the safe range [{low:g}, {high:g}] for nonzero "
                         f"weights: the optimum depends only on the ratio of state and input weights, and beyond "
                         f"that range float64 synthesis loses every digit; rescale Q and R_u together into it")


def check_noise(name: str, value: float) -> None:
    """Refuse a nonzero noise level (sigma_w, sigma_v of output feedback) outside NOISE_RANGE (0 is allowed:
    that noise is absent; a finite number >= 0 is assumed)."""
    low, high = NOISE_RANGE
    if value != 0 and not low <= value <= high:
        raise InputError(f"{name} = {value:.3g} is outside the safe range [{low:g}, {high:g}] for a nonzero noise "
                         f"level: the cost weighs the maps by its square, which beyond that range leaves the "
                         f"output-feedback solver no digits (or overflows); the design depends only on "
                         f"sigma_v / sigma_w, so rescale both into the range (0 means no noise)")


def check_coefficient(name: str, value: float, term: str) -> None:
    """Refuse a nonzero cost coefficient (the L1 weight mu, approximate localization's rob_coeff) outside
    COEFF_RANGE; `term` says what it weighs (a finite number >= 0 is assumed)."""
    low, high = COEFF_RANGE
    if value != 0 and not low <= value <= high:
        raise InputError(f"{name} = {value:.3g} is outside the safe range [{low:g}, {high:g}]: it weighs {term} "
                         f"against H2 in one Clarabel solve, which fails beyond that range; use a value inside "
                         f"it (or rescale Q and R_u, which set the H2 term's scale)")


def check_sensor_entries(C: sp.csr_array, where: str = "") -> None:
    """Refuse a measurement matrix C with an entry beyond ENTRY_MAX, or a sensor (row) whose largest |C|
    entry is below ACTUATOR_MIN: the same safe range as A and B (`where` prefixes the message)."""
    if C.nnz and float(np.abs(C.data).max()) > ENTRY_MAX:
        at = int(np.argmax(np.abs(C.data)))
        row = int(np.searchsorted(C.indptr, at, side="right") - 1)
        raise InputError(f"{where}C[{row}, {int(C.indices[at])}] = {C.data[at]:.3g} is beyond the safe range "
                         f"|C_ij| <= {ENTRY_MAX:g} (the range A and B have): the output-feedback recursion "
                         f"becomes too ill-conditioned for float64; rescale that sensor's output")
    if C.nnz:
        peak = np.zeros(C.shape[0])
        rows = np.repeat(np.arange(C.shape[0]), np.diff(C.indptr))
        np.maximum.at(peak, rows, np.abs(C.data))
        weak = np.flatnonzero((peak > 0) & (peak < ACTUATOR_MIN))
        if weak.size:
            q = int(weak[0])
            raise InputError(f"{where}sensor {q} (row {q} of C) reads its states with at most {peak[q]:.3g}, below "
                             f"the safe {ACTUATOR_MIN:g} (the range B's actuators have): its output is lost in "
                             f"float64 round-off; rescale that sensor's output, or remove the row")


def check_entries(A: sp.csr_array, B: sp.csr_array) -> None:
    """Refuse plant matrices with an entry beyond ENTRY_MAX, or an actuator whose largest |B| entry is
    below ACTUATOR_MIN (a column of zeros is left alone: that actuator simply acts on nothing)."""
    for label, mat in (("A", A), ("B", B)):
        if mat.nnz and float(np.abs(mat.data).max()) > ENTRY_MAX:
            where = int(np.argmax(np.abs(mat.data)))
            row = int(np.searchsorted(mat.indptr, where, side="right") - 1)
            raise InputError(f"{label}[{row}, {int(mat.indices[where])}] = {mat.data[where]:.3g} is beyond the safe "
                             f"range |{label}_ij| <= {ENTRY_MAX:g}: a state that grows more than a million-fold per "
                             f"step makes the synthesis's linear systems too ill-conditioned for float64; rescale "
                             f"the states (or shorten the sampling time)")
    if B.nnz:
        peak = np.zeros(B.shape[1])
        np.maximum.at(peak, B.indices, np.abs(B.data))
        weak = np.flatnonzero((peak > 0) & (peak < ACTUATOR_MIN))
        if weak.size:
            p = int(weak[0])
            raise InputError(f"actuator {p} (column {p} of B) reaches its states with at most {peak[p]:.3g}, below "
                             f"the safe {ACTUATOR_MIN:g}: it would need inputs beyond 1e12 to act, outside what "
                             f"float64 synthesis can weigh; rescale that input")


def check_radius_range(radius: float, what: str = "spectral radius") -> None:
    """Refuse a spectral radius above ENTRY_MAX (a finite number >= 0 is assumed)."""
    if radius > ENTRY_MAX:
        raise InputError(f"{what} {radius:.3g} is outside the safe range [0, {ENTRY_MAX:g}]: a state that grows "
                         f"more than a million-fold per step makes synthesis ill-conditioned in float64 (and the "
                         f"response over the horizon overflows); use a spectral radius <= {ENTRY_MAX:g}")


def growth_bound(A: sp.csr_array, limit: float) -> float:
    """An upper bound of A's spectral radius: the smaller of the 1- and inf-norms (O(nnz)), replaced by the
    spectral radius itself only when the norms exceed `limit` (dense up to 2000 states, else Lanczos; if
    that does not converge the norm bound stands)."""
    if A.nnz == 0:
        return 0.0
    absA = abs(A)
    bound = float(min(absA.sum(axis=1).max(), absA.sum(axis=0).max()))
    if bound <= limit:
        return bound
    try:
        if A.shape[0] <= 2000:
            return float(np.max(np.abs(np.linalg.eigvals(A.toarray()))))
        from scipy.sparse.linalg import eigs

        return float(abs(eigs(A.astype(float), k=1, which="LM", return_eigenvectors=False, tol=1e-8,
                              maxiter=2000)[0]))
    except Exception:  # noqa: BLE001 - no convergence (or too small for ARPACK): keep the norm bound
        return bound


def max_horizon_for(rho: float) -> int | None:
    """The longest horizon T with rho^T <= GROWTH_MAX (None: any, for rho <= 1)."""
    if rho <= 1:
        return None
    return max(1, int(math.log(GROWTH_MAX) / math.log(rho)))


def check_growth(A: sp.csr_array, horizon: int) -> None:
    """Refuse a horizon over which A could grow a response beyond GROWTH_MAX (rho^T), before synthesis."""
    rho = growth_bound(A, GROWTH_MAX ** (1.0 / max(1, int(horizon))))
    longest = max_horizon_for(rho)
    if longest is None or horizon <= longest:
        return
    raise InputError(f"horizon T = {horizon} is too long for this plant: with spectral radius {rho:.4g}, a mode the "
                     f"actuators cannot reach grows the response up to {rho:.4g}^{horizon} = "
                     f"1e{horizon * math.log10(rho):.0f} over the horizon and the H2 cost sums its square, beyond "
                     f"float64 (1e308); use T <= {longest} (so that rho^T <= {GROWTH_MAX:g}) or a smaller spectral "
                     f"radius")


def scale_trouble(A: sp.csr_array, B: sp.csr_array, Q, Ru, horizon: int) -> str:
    """What is badly scaled in the data of a synthesis, for a numerical failure's advice ("" when the data is
    well scaled, so that "rescale" would not help): |A|, the largest |B| entry of each actuator, the ratio of
    the largest to the smallest weight of Q and R_u together (against WELL_WEIGHED), and the growth bound
    |A|^T over the horizon, the others against WELL_SCALED."""
    problems = []
    if A.nnz:
        peak = float(np.abs(A.data).max())
        if peak > WELL_SCALED:
            problems.append(f"|A| reaches {peak:.3g}")
    if B.nnz:
        low = np.zeros(B.shape[1])
        np.maximum.at(low, sp.csr_array(B).indices, np.abs(sp.csr_array(B).data))
        low = low[low > 0]
        if low.size and (low.min() < 1.0 / WELL_SCALED or low.max() > WELL_SCALED):
            problems.append(f"the actuators' largest |B| entries span {low.min():.3g} .. {low.max():.3g}")
    weights = np.concatenate([_magnitudes(Q)[1], _magnitudes(Ru)[1]])
    if weights.size and weights.max() / weights.min() > WELL_WEIGHED:
        problems.append(f"the weights span {weights.min():.3g} .. {weights.max():.3g}")
    rho = growth_bound(A, WELL_SCALED ** (1.0 / max(1, int(horizon))))
    if rho > 1 and int(horizon) * math.log10(rho) > math.log10(WELL_SCALED):
        problems.append(f"a response may grow by {rho:.3g}^{int(horizon)} = 1e{int(horizon) * math.log10(rho):.0f} "
                        f"over the horizon")
    return "; ".join(problems)
