"""Realizations: one module per way of building a controller from its closed-loop maps (LQR,
M-Design, and the SLS realizations of conventions section 8), each behind the interface of
realizations/base.py, found through the registry (`realization_for(method, realization)`,
`realization_of_graph(graph)`)."""

from mesocircuit.realizations.base import (Gains, RealizationBase, realization_for, realization_of_graph, register,
                                           registered)
from mesocircuit.realizations import lqr, mdesign, patch, wires, broadcast, plant_model, output_feedback, iop  # noqa: F401,E402,E501

__all__ = ["Gains", "RealizationBase", "realization_for", "realization_of_graph", "register", "registered",
           "response", "read_gains"]


def read_gains(graph) -> Gains:
    """The gains a compiled graph holds, read back by the realization it records."""
    return realization_of_graph(graph, "read_gains").read_gains(graph)


def response(A, B, method, R, M, steps: int, K=None, transposed: bool = False, chunk: int = 4096,
             realization=None):
    """The maps-level response of `method`'s realization (default: its default one) on maps R, M (or
    the static K for LQR), as realizations/_response.py describes: a generator of (j0, j1, X, U)."""
    return realization_for(method, realization).response_of(A, B, R, M, K, steps, transposed, chunk)
