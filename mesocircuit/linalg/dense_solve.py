"""The dense symmetric solves of the column-wise synthesis, with scipy.linalg loaded on the first solve
rather than at import (a command that only reads a graph never needs it): LAPACK's LDL' driver and the
reduced-Hessian solver."""

from __future__ import annotations

from functools import cache

import numpy as np

__all__ = ["ldl_solvers", "psd_solver"]


@cache
def ldl_solvers():
    """LAPACK ?sysv (Bunch-Kaufman LDL') for float64, and ?sytrs to reuse its factorization."""
    import scipy.linalg as sla

    return sla.get_lapack_funcs("sysv", (np.zeros((1, 1)),)), sla.get_lapack_funcs("sytrs", (np.zeros((1, 1)),))


def psd_solver(G: np.ndarray):
    """x -> G^-1 x for the reduced Hessian: Cholesky when positive definite, else the minimum-norm
    least-squares solution (a singular state weight leaves the optimum non-unique; any one serves)."""
    import scipy.linalg as sla

    try:
        factor = sla.cho_factor(G, check_finite=False)
        if np.all(np.isfinite(factor[0])):
            return lambda x: sla.cho_solve(factor, x, check_finite=False)
    except np.linalg.LinAlgError:
        pass
    pinv = np.linalg.pinv(G, rcond=max(G.shape[0], 1) * float(np.finfo(float).eps), hermitian=True)
    return lambda x: pinv @ x
