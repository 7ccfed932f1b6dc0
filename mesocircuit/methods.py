"""The names of the synthesis methods, in one place: synthesis/ solves them, graph/ records them
(the two layers import nothing of each other, so the names live here)."""

__all__ = ["METHODS", "METHOD_TITLES"]

METHODS = ("lqr", "mdesign", "sls")
METHOD_TITLES = {"lqr": "LQR", "mdesign": "M-Design", "sls": "SLS"}
