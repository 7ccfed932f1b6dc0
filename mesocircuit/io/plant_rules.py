"""The checks a user's own matrices get whichever way they arrive (a .npz/.mat plant file, or
`mc.plant_from_matrices` from Python): one rule each, so the file loader (plant_files.py) and the
API (plant_matrices.py) cannot drift apart. Pure NumPy/SciPy."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError

__all__ = ["refuse_continuous_looking", "check_dt", "check_input_matrix_shape"]


def _shape(value) -> tuple | None:
    shape = getattr(value, "shape", None)
    if shape is None:
        try:
            shape = np.shape(value)
        except Exception:  # noqa: BLE001 - not array-like: the builder says what is wrong
            return None
    return tuple(int(s) for s in shape)


def check_dt(dt, where: str = "") -> float | None:
    """`dt` (the sampling time A was discretized with) as a float > 0, or None when not given;
    dt = 0 marks a continuous-time A, which is refused."""
    at = f"{where}: " if where else ""
    if dt is None:
        return None
    arr = np.asarray(dt)
    if arr.dtype.kind not in "biuf" or arr.size != 1 or not np.isfinite(arr.astype(float).ravel()[0]) \
            or float(arr.ravel()[0]) < 0:
        raise InputError(f"{at}dt must be one real number > 0 (the sampling time), got {arr.ravel()[:4].tolist()}")
    value = float(arr.ravel()[0])
    if value == 0:
        raise InputError(f"{at}dt = 0 marks A as continuous-time; mesocircuit needs the discrete-time plant "
                         f"x(t+1) = A x(t) + B u(t): discretize it (control.c2d or scipy.signal.cont2discrete "
                         f"with your sampling time) and give dt > 0")
    return value


def refuse_continuous_looking(A, where: str = "", dt=None, how: str = "store dt = <sampling time> beside it") -> None:
    """An A whose diagonal is nowhere positive and somewhere negative reads like a continuous-time
    generator (damping on the diagonal); a sampled plant has diagonal entries near +1. Without a dt
    saying it is discrete-time, the program does not guess which it is: it asks. `how` says how to
    give dt where the matrices came from (a file: store it beside A; Python: the dt argument)."""
    if dt is not None:
        return
    at = f"{where}: " if where else ""
    if not sp.issparse(A):
        try:
            A = np.asarray(A)
        except Exception:  # noqa: BLE001
            return
        if A.ndim != 2 or A.dtype.kind not in "biuf":
            return  # not a real matrix: the builder says what is wrong with it
    diag = np.asarray(A.diagonal() if sp.issparse(A) else np.diagonal(A), dtype=float)
    if diag.size and np.all(diag <= 0) and np.any(diag < 0):
        raise InputError(f"{at}A looks continuous-time (no positive diagonal entry, {int((diag < 0).sum())} "
                         f"negative ones), and mesocircuit does not guess: discretize it (control.c2d or "
                         f"scipy.signal.cont2discrete with your sampling time dt); if A already is discrete-time, "
                         f"{how}")


def check_input_matrix_shape(A, B, where: str = "") -> None:
    """B must be n_states x n_inputs; a B of shape (m, n) where A is n x n and m != n is almost
    always B transposed, and the message says so."""
    at = f"{where}: " if where else ""
    a, b = _shape(A), _shape(B)
    if a is None or b is None or len(a) != 2 or len(b) != 2 or a[0] != a[1]:
        return
    n = a[0]
    if b[0] != n:
        hint = (f"; it looks transposed (B has {n} columns, one per state): pass B.T, shape ({b[1]}, {b[0]})"
                if b[1] == n else "")
        raise InputError(f"{at}B has shape {b} but A has {n} states; B must be (n_states x n_inputs), i.e. {n} "
                         f"rows{hint}")
