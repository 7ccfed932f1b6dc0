"""The checks of SynthesisProblem's fields that belong to the optional design tools (rfd, approximate
localization), kept apart from the modules that solve them: SynthesisProblem.__post_init__ calls these,
and rfd.py / approx_local.py call synthesize, so importing the solvers from here would put every
synthesis module on one import cycle."""

from __future__ import annotations

import math

import numpy as np

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.scale import check_coefficient

__all__ = ["RFD_VARIANTS", "check_rfd", "check_rob_coeff", "robust_coefficient"]

RFD_VARIANTS = ("all-k", "m1")


def check_rfd(problem) -> None:
    """The rfd fields of a problem (called from SynthesisProblem.__post_init__)."""
    sensors = getattr(problem, "rfd_sensors", None)
    if sensors is not None:
        if isinstance(sensors, bool) or not isinstance(sensors, (int, float, np.integer, np.floating)) \
                or not np.isfinite(sensors) or sensors < 0:
            raise InputError(f"rfd_sensors must be a finite number lambda >= 0 (the group-lasso weight on the columns "
                             f"of N and L, one group per sensor), got {sensors!r}")
        if problem.method != Method.SLS:
            raise InputError(f"rfd_sensors chooses sensors for output-feedback SLS; method '{problem.method}' has "
                             f"none: use method \"sls\" with feedback = \"output\"")
    lam, variant = problem.rfd, problem.rfd_variant
    if variant not in RFD_VARIANTS:
        raise InputError(f"rfd_variant '{variant}' is unknown; choose one of {', '.join(RFD_VARIANTS)}")
    if lam is None:
        return
    if isinstance(lam, bool) or not isinstance(lam, (int, float, np.integer, np.floating)) or not np.isfinite(lam) \
            or lam < 0:
        raise InputError(f"rfd must be a finite number lambda >= 0 (the group-lasso weight on M's rows), got {lam!r}")
    if variant == "m1" and problem.method == Method.MDESIGN and problem.causal:
        raise InputError("rfd_variant 'm1' is SLSpy's rule for strictly causal designs (M(0) = 0); causal "
                         "M-Design has M(0) free: use rfd_variant \"all-k\" or causal = false")


def check_rob_coeff(problem) -> float:
    """A SynthesisProblem's approx_locality (rob_coeff) as a float > 0, or InputError; SLS with the H2 objective
    only (SLSpy's approximately localized examples; the H-inf and L1 objectives would be a second coupled cost)."""
    value, method = problem.approx_locality, problem.method
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value) or value <= 0:
        raise InputError(f"approx_locality (rob_coeff) must be a finite number > 0, got {value!r}; 1000 weighs "
                         f"the locality violation Delta heavily, leave it unset (None) for exact locality")
    check_coefficient("approx_locality (rob_coeff)", float(value), "the locality violation gamma")
    if method != Method.SLS:
        raise InputError(f"approx_locality relaxes the SLS recursion R(k+1) = A R(k) + B M(k); method '{method}' "
                         f"has none to relax: use method \"sls\" or drop approx_locality")
    if problem.objective != "h2" or problem.l1_weight:
        raise InputError(f"approx_locality adds rob_coeff * gamma to the H2 cost only; objective "
                         f"'{problem.objective}' (l1_weight {problem.l1_weight:g}) is not combined with it: use "
                         f"objective \"h2\" with l1_weight 0, or drop approx_locality")
    return float(value)


def robust_coefficient(problem, robust) -> float:
    """`SynthesisProblem(robust=c)` (SLSpy's SLS_Cons_Robust: [zI - A, -B][R; M] = I + Delta, ||Delta||_inf <= gamma,
    cost + c gamma): the coefficient approx_locality holds. SLSpy's SLS_Cons_ApproxdLocalized is SLS_Cons_Robust plus
    SLS_Cons_dLocalized, so both name one problem, with or without the problem's locality; InputError when both
    are given different values."""
    other = problem.approx_locality
    if other is not None and not (isinstance(other, (int, float)) and isinstance(robust, (int, float))
                                  and float(other) == float(robust)):
        raise InputError(f"robust = {robust!r} and approx_locality = {other!r} set one coefficient (approximate "
                         f"localization is robust SLS with a locality): give one of them")
    if isinstance(robust, bool) or not isinstance(robust, (int, float, np.integer, np.floating)) \
            or not math.isfinite(robust) or robust <= 0:
        raise InputError(f"robust (the coefficient of gamma, SLSpy's SLS_Cons_Robust) must be a finite number > 0, "
                         f"got {robust!r}; leave it unset (None) for the exact recursion")
    return float(robust)
