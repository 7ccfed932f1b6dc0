"""Realizations: one module per way of building a controller from its closed-loop maps (LQR,
M-Design, and the SLS realizations of conventions section 8), each behind the interface of
realizations/base.py, found through the registry (`realization_for(method, realization)`,
`realization_of_graph(graph)`). Importing the package registers every built-in realization: each module
calls `register` as it is imported, below."""

from mesocircuit.realizations.base import (Gains, RealizationBase, read_gains, realization_for, realization_of_graph,
                                           register, registered, response)
from mesocircuit.realizations import lqr, mdesign, patch, wires, broadcast, plant_model, output_feedback, iop  # noqa: F401

__all__ = ["Gains", "RealizationBase", "realization_for", "realization_of_graph", "register", "registered",
           "response", "read_gains"]
