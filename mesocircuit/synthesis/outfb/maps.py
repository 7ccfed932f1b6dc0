"""The solved output-feedback closed loop (conventions section 9): the frozen `OutputFeedbackMaps`, its H2
cost and the residuals of section 9's equations."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from mesocircuit.synthesis.display import outfb_maps_repr
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.outfb.measurement import Measurement
from mesocircuit.synthesis.outfb.qp import FAMILIES, OutputFeedbackSupports
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["OutputFeedbackMaps", "h2_cost", "residuals"]


@dataclass(frozen=True, eq=False)
class OutputFeedbackMaps:
    """The solved output-feedback closed loop (section 9): R(k) n x n, N(k) n x p, M(k) m x n, L(k) m x p for
    k = 0..T, CSR arrays holding only support entries. `h2_cost` is section 9's H2 (independent noises,
    stacked); `reference_cost` the centralized optimal controller with the same information (Kalman filter
    in current-estimator form + LQR; None when not computed), `normalized_cost` their ratio.
    `feasibility_residual[e]` is the max-abs violation of equation block e (EQUATION_NAMES), `residual`
    the tails A R(T) + B M(T), A N(T) + B L(T), R(T) A + N(T) C, M(T) A + L(T) C (None for FIR)."""

    plant: Plant
    problem: SynthesisProblem
    measurement: Measurement
    R: tuple
    N: tuple
    M: tuple
    L: tuple
    supports: OutputFeedbackSupports
    h2_cost: float
    reference_cost: float | None
    feasibility_residual: np.ndarray
    residual: tuple | None
    solver: str
    status: str = "optimal"
    solve_time: float = 0.0
    iterations: int = 0
    notes: tuple = field(default=())
    reference_note: str = ""
    convergence: object = None      # the ADMM's ADMMReport (iterations, residuals, classes) when it solved
    rfd: object = None              # rfd_sensors.SensorRfdRecord when rfd_sensors chose the sensors

    def __repr__(self) -> str:  # one line (synthesis/display.py)
        return outfb_maps_repr(self)

    @property
    def horizon(self) -> int:
        return len(self.R) - 1

    @property
    def method(self) -> str:
        """The design's method as compile_maps records it: an SLS design (section 9's maps)."""
        return Method.SLS.value

    @property
    def normalized_cost(self) -> float | None:
        ref = self.reference_cost
        if ref is None or ref <= 1e-12 * max(1.0, abs(self.h2_cost)):
            return None
        return self.h2_cost / ref

    @property
    def residual_norm(self) -> float:
        return 0.0 if self.residual is None else float(max(sp.linalg.norm(r) for r in self.residual))

    def maps(self) -> dict:
        """{'R': (R(0), ..., R(T)), 'N': ..., 'M': ..., 'L': ...}: what the compiler reads."""
        return {"R": self.R, "N": self.N, "M": self.M, "L": self.L}


def h2_cost(maps: dict, Q, Ru, meas: Measurement) -> float:
    """sigma_w^2 sum_k (||Q^1/2 R(k)||^2 + ||Ru^1/2 M(k)||^2) + sigma_v^2 sum_k (||Q^1/2 N(k)||^2 + ||Ru^1/2 L(k)||^2)."""
    total = 0.0
    for f, W, s in (("R", Q, meas.sigma_w), ("M", Ru, meas.sigma_w), ("N", Q, meas.sigma_v), ("L", Ru, meas.sigma_v)):
        if s == 0:
            continue
        stacked = sp.hstack([sp.csr_array(x) for x in maps[f]], format="csr")
        if stacked.nnz:
            total += s * s * float(stacked.multiply(sp.csr_array(W) @ stacked).sum())
    return total


def residuals(plant: Plant, meas: Measurement, maps: dict, fir: bool):
    """Max-abs violation of each equation block of section 9 over k, and the four tails at T."""
    A, B, C = plant.A, plant.B, meas.C
    R, N, M, L = (maps[f] for f in FAMILIES)
    T = len(R) - 1
    out = np.zeros(5)

    def worst(x):
        x = sp.csr_array(x)
        return float(np.abs(x.data).max(initial=0.0))

    out[4] = worst(R[1] - sp.identity(plant.n_states, format="csr"))
    for k in range(0, T):
        if k >= 1:
            out[0] = max(out[0], worst(R[k + 1] - A @ R[k] - B @ M[k]))
            out[2] = max(out[2], worst(R[k + 1] - R[k] @ A - N[k] @ C))
        out[1] = max(out[1], worst(N[k + 1] - A @ N[k] - B @ L[k]))
        out[3] = max(out[3], worst(M[k + 1] - M[k] @ A - L[k] @ C))
    tails = (sp.csr_array(A @ R[T] + B @ M[T]), sp.csr_array(A @ N[T] + B @ L[T]),
             sp.csr_array(R[T] @ A + N[T] @ C), sp.csr_array(M[T] @ A + L[T] @ C))
    if fir:
        for e, tail in enumerate(tails):
            out[e] = max(out[e], worst(tail))
        return out, None
    return out, tails
