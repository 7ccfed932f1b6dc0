"""The implemented closed loop's health report, and the loops the realizations share (conventions section 7).

Each realization answers `health(graph)` (realizations/base.py) with a `HealthReport` built here from the
gains the graph kept: SLS (a loop closing as x = R psi, u = M psi, `psi_loop_health`): with the kept gains
R~, M~ the loop is psi = (I + sum_k D_k z^-k)^-1 w (linalg/companion.py). When only D_T is nonzero (every
gain kept, or the dropped ones cancel) its poles are the T-th roots of the eigenvalues of Delta_T and the
radius is rho(Delta_T)^(1/T) (exactly 0 for FIR, where Delta_T = 0; through the Fourier modes of the plant's
node translation when Delta_T is block-circulant under it); otherwise (gains dropped: R~, M~ violate
feasibility) it is the companion radius of the nonzero D_k. LQR: rho(A + B K) (`lqr_health`). M-Design
(u = M w never feeds the state back): the plant's own rho(A) (`open_loop_health`). `health_report` turns a
radius into the verdict: stable when its rigorous upper bound is below 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import scipy.sparse as sp

from mesocircuit.realizations.display import health_html, health_repr
from mesocircuit.core.methods import Method
from mesocircuit.linalg import companion
from mesocircuit.linalg.companion import companion_radius_of, feasibility_defects
from mesocircuit.linalg.fourier_modes import modal_companion_radius
from mesocircuit.linalg.spectral import SpectralRadius, dense_radius, spectral_radius_of
from mesocircuit.synthesis.approx_local import implemented_delta_loop

__all__ = ["HealthReport", "health_report", "lqr_health", "open_loop_health", "psi_loop_health",
           "delta_health", "sls_designed_health", "RESIDUAL_NORM", "UNCHECKED_HINT"]

# what HealthReport.warning suggests for an unstable truncated SLS loop when nothing was re-solved to check it
UNCHECKED_HINT = ("; lengthen the horizon, widen the locality or use fir (not checked here: compile the spec for "
                  "remedies re-solved and checked)")
# the norm in which ||Delta_T|| is reported (report and JSON say so)
RESIDUAL_NORM = "frobenius"


@dataclass(frozen=True)
class HealthReport:
    """The implemented closed loop's health: its spectral radius (a rigorous bracket `bounds`, `exact`),
    the verdict `stable` (None: undecided or unknown), for truncated SLS designs ||Delta_T|| and rho(Delta_T),
    the `note` naming how the radius was found, and the `warning` of an unstable loop (None when healthy)."""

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

    def __repr__(self) -> str:  # one line, for notebooks and logs (realizations/display.py)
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


def health_report(method, truncated, residual, delta_radius, rho: SpectralRadius) -> HealthReport:
    """The HealthReport of a loop of spectral radius `rho`: stable when its upper bound is below 1, unstable
    when its lower bound reaches 1, else (or NaN: not computed) undecided."""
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


def lqr_health(K, plant) -> HealthReport:
    """rho(A + B K) of a static gain K (from the graph)."""
    rho = dense_radius((plant.A + plant.B @ sp.csr_array(K)).toarray(), "A + BK (gains from the graph)")
    return health_report(Method.LQR.value, False, None, None, rho)


def open_loop_health(plant, method, truncated, what: str) -> HealthReport:
    """A loop that never feeds the state back: its radius is the plant's own rho(A)."""
    return health_report(Method(method).value, truncated, None, None,
                         spectral_radius_of(plant.A, f"A (the plant: {what})"))



def psi_loop_health(graph, gains) -> HealthReport:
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
            return health_report(Method.SLS.value, not graph.provenance.fir, norm, 0.0, _ZERO_GRAPH)
        return delta_health(Method.SLS.value, norm, delta, T, where, plant)
    delta_rho = spectral_radius_of(delta, "Delta_T")
    rho = companion_radius_of(D, plant=plant)
    dropped = graph.provenance.gains_dropped
    why = (f"the kept gains violate feasibility at k = {_ks(lower_k)}"
           + (f" ({dropped} gains dropped by the tolerance)" if dropped else ""))
    rho = SpectralRadius(rho.value, rho.lower, rho.upper, rho.exact, f"{why}: {rho.note}")
    return health_report(Method.SLS.value, not graph.provenance.fir, norm, delta_rho.value, rho)


_ZERO_GRAPH = SpectralRadius(0.0, 0.0, 0.0, True, "exact: the kept gains are feasible and Delta_T = 0 (to "
                             "round-off), so every pole is at 0")


def _ks(ks: list) -> str:
    return ", ".join(str(k) for k in ks[:6]) + (f", ... ({len(ks)} of them)" if len(ks) > 6 else "")


def sls_designed_health(maps) -> HealthReport:
    """Health of the loop the compiled controller of SLS `maps` runs, from the maps (every gain kept): the
    rho(Delta_T)^(1/T) of the exact recursion (0 for FIR), or every D_k of maps off it (approximate
    localization, refinement)."""
    method = maps.method
    plant = maps.plant
    if getattr(maps, "off_recursion", False):   # approximate localization, refinement: every D_k, not only D_T
        tail = 0.0 if maps.residual is None else spectral_radius_of(maps.residual).value
        return health_report(method, not maps.problem.fir, maps.residual_norm, tail, implemented_delta_loop(
            plant, maps.R, maps.M)[1])
    if maps.problem.fir or maps.residual is None:
        return health_report(method, False, 0.0, 0.0, _ZERO)
    return delta_health(method, float(maps.residual_norm), maps.residual, maps.horizon, "", plant)


_ZERO = SpectralRadius(0.0, 0.0, 0.0, True, "exact: FIR, Delta_T = 0, so every pole is at 0")


def delta_health(method, residual_norm, delta_matrix, T: int, where: str, plant=None) -> HealthReport:
    """The HealthReport of a loop whose only nonzero D_k is D_T = -Delta_T: rho(Delta_T)^(1/T)."""
    delta = spectral_radius_of(delta_matrix, "Delta_T" + where)
    if not delta.exact and plant is not None and companion.FOURIER_MODES:
        delta = _modal_delta(delta, delta_matrix, plant, where)
    root = delta.root(T)
    root = SpectralRadius(root.value, root.lower, root.upper, root.exact, f"rho(Delta_T)^(1/{T}); {delta.note}")
    return health_report(method, True, residual_norm, delta.value, root)


def _modal_delta(delta: SpectralRadius, delta_matrix, plant, where: str) -> SpectralRadius:
    """rho(Delta_T) exactly through the Fourier modes of the plant's node translation when Delta_T is
    block-circulant under it (linalg/fourier_modes.py); else `delta`, its note saying why."""
    modal = modal_companion_radius([sp.csr_array(delta_matrix)], plant)
    if modal.radius is None:
        return SpectralRadius(delta.value, delta.lower, delta.upper, False, f"{delta.note}; {modal.reason}")
    n = delta_matrix.shape[0]
    return SpectralRadius(modal.radius, modal.radius, modal.radius, True,
                          f"Delta_T{where} ({n} x {n}) {modal.note.replace('D_k', 'Delta_T')}")

