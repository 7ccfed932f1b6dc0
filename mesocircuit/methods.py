"""The names of the synthesis methods (and of the solvers), in one place: synthesis/ solves them,
graph/ records them, the spec schema offers them (these layers import nothing of each other, and
`mesocircuit --help` must not load synthesis/, so the names live here)."""

__all__ = ["METHODS", "METHOD_TITLES", "SOLVERS"]

METHODS = ("lqr", "mdesign", "sls")
METHOD_TITLES = {"lqr": "LQR", "mdesign": "M-Design", "sls": "SLS"}
SOLVERS = ("auto", "columnwise", "cvxpy")
