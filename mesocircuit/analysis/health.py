"""Numerical health of an implemented controller: the truncation residual Delta = A R(T) + B M(T)
and whether the closed loop of the *implementation* (plant + compiled graph, as executed) is
internally stable, i.e. the spectral radius of its one-step map Phi is below 1 - the check the SLS
toolboxes make for truncated (non-FIR) designs, where R, M are no longer the exact closed loop."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesocircuit.analysis.structure import check_maps
from mesocircuit.graph.execute import lower
from mesocircuit.graph.ir import SignalGraph

__all__ = ["HealthReport", "numerical_health", "DENSE_LIMIT", "SPARSE_LIMIT"]

# state dimension up to which the spectral radius is computed densely (exact), and sparsely (ARPACK)
DENSE_LIMIT = 2500
SPARSE_LIMIT = 400_000


@dataclass(frozen=True)
class HealthReport:
    method: str | None               # None: the graph does not record it
    truncated: bool | None           # None: unknown (no method or no fir flag recorded)
    residual_norm: float | None       # ||Delta||_F (None for LQR / no maps)
    spectral_radius: float | None     # of the implementation's closed loop (None when not computed)
    stable: bool | None
    state_dimension: int
    note: str

    def __repr__(self) -> str:  # one line, for notebooks and logs (mesocircuit.notebook)
        from mesocircuit.notebook import health_repr

        return health_repr(self)

    @property
    def warning(self) -> str | None:
        if self.stable is False and self.method == "mdesign":
            return (f"the M-Design realization u = M w is not internally stable (spectral radius "
                    f"{self.spectral_radius:.4f} >= 1): it feeds sensed disturbances forward and never the "
                    f"state back, so the plant's unstable modes grow from any model error; use method sls")
        if self.stable is False:
            return (f"the implemented closed loop is NOT internally stable (spectral radius "
                    f"{self.spectral_radius:.4f} >= 1): the truncation residual ||Delta|| = "
                    f"{self.residual_norm:.3g} feeds back; lengthen the horizon, widen the locality or use fir")
        return None

    def to_dict(self) -> dict:
        return {"method": self.method, "truncated": self.truncated, "residual_norm": self.residual_norm,
                "spectral_radius": self.spectral_radius, "stable": self.stable,
                "state_dimension": self.state_dimension, "note": self.note}


def numerical_health(graph: SignalGraph, maps=None) -> HealthReport:
    """Health of the implemented loop; the truncation residual needs `maps` (None: unavailable)."""
    method = graph.method
    fir = graph.provenance.fir
    if method == "lqr":
        truncated = False
    else:
        truncated = None if method is None or fir is None else not fir
    residual = None
    if maps is not None and method != "lqr":
        maps = check_maps(graph, maps, "numerical_health")
        residual = 0.0 if maps.residual is None else float(maps.residual_norm)
    low = lower(graph)
    dim = low.n_z
    rho, note = _spectral_radius(low, dim)
    stable = None if rho is None else bool(rho < 1.0 - 1e-9)
    return HealthReport(method=method, truncated=truncated, residual_norm=residual, spectral_radius=rho, stable=stable,
                        state_dimension=dim, note=note)


def _spectral_radius(low, dim: int) -> tuple[float | None, str]:
    """Largest |eigenvalue| of the lowered step's Phi (expanded only when it will be used)."""
    if dim == 0:
        return 0.0, "no state"
    if dim <= DENSE_LIMIT:
        from threadpoolctl import threadpool_limits

        # one BLAS thread: the same bits whatever thread pool the caller's process has set up
        with threadpool_limits(1):
            return float(np.abs(np.linalg.eigvals(low.Phi.toarray())).max()), "dense eigenvalues"
    if dim > SPARSE_LIMIT:
        return None, (f"not computed: the implementation has {dim:,} states (> {SPARSE_LIMIT:,}); "
                      f"check stability on a smaller instance of the same design")
    from scipy.sparse.linalg import ArpackNoConvergence, eigs

    try:
        val = eigs(low.Phi.astype(float), k=1, which="LM", return_eigenvectors=False, maxiter=5000, tol=1e-8)
        return float(np.abs(val).max()), "ARPACK (largest magnitude)"
    except ArpackNoConvergence:
        return None, "not computed: ARPACK did not converge"
