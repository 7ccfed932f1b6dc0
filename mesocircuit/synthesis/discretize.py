"""Continuous-time plants made discrete-time: x' = A x + B u sampled every `dt` with a zero-order hold on u
(scipy.signal.cont2discrete; python-control's c2d gives the same matrices), for a plant file that declares
continuous time (dt = 0) or a continuous python-control system, when the user gives the sampling time.
The disturbance then enters the sampled plant as x(t+1) = Ad x(t) + Bd u(t) + w(t) (conventions section 2)."""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError

__all__ = ["discretize", "check_sampling_time", "discretization_note", "discretization_record", "DISCRETIZATION_METHOD",
           "MAX_DISCRETIZE_STATES"]

DISCRETIZATION_METHOD = "zoh"
# the matrix exponential is dense: (n + m)^2 doubles and O((n + m)^3) work
MAX_DISCRETIZE_STATES = 4000


def check_sampling_time(dt, where: str = "") -> float:
    """`dt` as a float > 0 (finite), or InputError naming where it came from."""
    at = f"{where}: " if where else ""
    ok = not isinstance(dt, bool) and isinstance(dt, (int, float, np.integer, np.floating))
    if not ok or not math.isfinite(float(dt)) or float(dt) <= 0:
        raise InputError(f"{at}the sampling time dt must be one number > 0 (seconds, or your time unit), got {dt!r}")
    return float(dt)


def discretize(A, B, dt, where: str = ""):
    """(Ad, Bd) of the continuous-time x' = A x + B u under a zero-order hold with sampling time `dt`:
    Ad = exp(A dt), Bd = integral_0^dt exp(A s) ds B (scipy.signal.cont2discrete, method "zoh").

    Parameters
    ----------
    A, B : array_like or sparse
        The continuous-time matrices, n x n and n x m.
    dt : float
        The sampling time, > 0.

    Returns
    -------
    (Ad, Bd) : tuple of ndarray

    Examples
    --------
    >>> Ad, Bd = discretize([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], 0.5)
    >>> Ad.tolist(), Bd.ravel().tolist()
    ([[1.0, 0.5], [0.0, 1.0]], [0.125, 0.5])
    """
    from scipy.signal import cont2discrete

    dt = check_sampling_time(dt, where)
    at = f"{where}: " if where else ""
    A = A.toarray() if sp.issparse(A) else np.asarray(A, dtype=float)
    B = B.toarray() if sp.issparse(B) else np.asarray(B, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or B.ndim != 2 or B.shape[0] != A.shape[0]:
        raise InputError(f"{at}A must be n x n and B n x m to be discretized, got A {A.shape} and B {B.shape}")
    if A.shape[0] > MAX_DISCRETIZE_STATES:
        raise InputError(f"{at}{A.shape[0]} states is more than the {MAX_DISCRETIZE_STATES} a dense zero-order hold "
                         f"discretizes here; discretize the plant yourself and store it with dt > 0")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise InputError(f"{at}A or B has NaN or inf entries; replace them with finite numbers")
    Ad, Bd, _, _, _ = cont2discrete((A, B, np.zeros((0, A.shape[0])), np.zeros((0, B.shape[1]))), dt,
                                    method=DISCRETIZATION_METHOD)
    if not (np.all(np.isfinite(Ad)) and np.all(np.isfinite(Bd))):
        raise InputError(f"{at}the zero-order hold with dt = {dt:g} overflows float64 (exp(A dt) is too large); "
                         f"give a smaller dt")
    return Ad, Bd


def discretization_note(dt: float, source: str) -> str:
    """The line reports show: which method, which dt, from what."""
    return (f"zero-order hold (scipy.signal.cont2discrete, method 'zoh') with dt = {dt:g}, from the continuous-time "
            f"{source}")


def discretization_record(plant) -> dict | None:
    """What the JSON reports say of a discretized plant ({"method", "dt", "note"}); None when it was given
    discrete-time."""
    if getattr(plant, "discretization", None) is None:
        return None
    return {"method": DISCRETIZATION_METHOD, "dt": float(plant.dt), "note": plant.discretization}
