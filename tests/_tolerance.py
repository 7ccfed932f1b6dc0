"""Tolerances for comparing computed floats in the tests (issue 21): relative to the problem's
scale, and never within 100x of round-off.

A value that went through a T-step recursion, a sparse product or a solver carries round-off of a
few hundred eps times its scale (eps = 2.2e-16), more with BLAS's summation order and transient
growth. REL = 1e-9 of the scale is ~4.5e6 eps: far above that on any CPU and BLAS, and still far
below any error a test means to catch (a corrupted gain, a missed term, a wrong lag: 1e-6 and up).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

EPS = float(np.finfo(float).eps)
REL = 1e-9


def scale(*values) -> float:
    """The largest |entry| among `values` (arrays, sparse arrays, numbers, or sequences of them,
    NaN ignored), at least 1: the size against which round-off is measured."""
    peak = 1.0
    for value in values:
        if sp.issparse(value):
            data = value.data
        elif isinstance(value, (list, tuple)):
            peak = max(peak, scale(*value))
            continue
        else:
            data = np.asarray(value, dtype=float)
        if data.size:
            peak = max(peak, float(np.nanmax(np.abs(data), initial=0.0)))
    return peak


def close(*values, rel: float = REL) -> float:
    """An absolute tolerance for values of the size of `values`: rel times their scale."""
    assert rel >= 1e4 * EPS, f"rel = {rel:g} is within reach of round-off ({EPS:.1e})"
    return rel * scale(*values)


def maps_tol(maps, rel: float = REL) -> float:
    """close() for responses compared with ClosedLoopMaps: the scale of every R(k) and M(k)."""
    return close(maps.R, maps.M, rel=rel)
