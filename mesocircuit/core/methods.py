"""The names of the synthesis methods, of the realizations of a design and of the solvers, in one
place: synthesis/ solves them, realizations/ builds them, graph/ records them, the spec schema offers
them (these layers import nothing of each other, and `mesocircuit --help` must not load synthesis/
or numpy, so the names live here, in the standard library alone).

`Method` and `Realization` are str-valued enums: a member equals its JSON string (Method.SLS ==
"sls"), prints as it (f"{Method.SLS}" is "sls") and json.dumps writes it as it, so files and
reports keep their strings."""

from __future__ import annotations

from enum import Enum

__all__ = ["LOCALITY_GRAPHS", "Method", "Realization", "METHODS", "METHOD_TITLES", "REALIZATIONS", "REALIZATION_TITLES",
           "SOLVERS", "method_of", "realization_of", "DEFAULT_REALIZATION"]


class _Name(str, Enum):
    """A str-valued name: equal to, formatted as and hashed as its string value."""

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)

    def __repr__(self) -> str:
        return f"{type(self).__name__}.{self.name}"

    __hash__ = str.__hash__


class Method(_Name):
    """How the closed-loop maps are synthesized (conventions section 1)."""

    LQR = "lqr"
    MDESIGN = "mdesign"
    SLS = "sls"

    @property
    def title(self) -> str:
        return METHOD_TITLES[self.value]


class Realization(_Name):
    """How a design is built as a signal-flow graph (conventions sections 4 and 8). LQR and M-Design
    have one realization each (named after the method); an SLS design has four."""

    LQR = "lqr"
    MDESIGN = "mdesign"
    PATCH = "patch"
    WIRES = "wires"
    BROADCAST = "broadcast"
    PLANT_MODEL = "plant-model"
    OUTPUT_FEEDBACK = "output-feedback"
    IOP = "iop"

    @property
    def title(self) -> str:
        return REALIZATION_TITLES[self.value]


METHODS = tuple(Method)
METHOD_TITLES = {"lqr": "LQR", "mdesign": "M-Design", "sls": "SLS"}
REALIZATIONS = tuple(Realization)
REALIZATION_TITLES = {"lqr": "LQR (u = K x)", "mdesign": "M-Design (u = M w)", "patch": "SLS memory patch",
                      "wires": "SLS delayed wires", "broadcast": "SLS broadcast histories",
                      "plant-model": "SLS plant model (efference copy)",
                      "output-feedback": "SLS output feedback (beta and y histories)",
                      "iop": "IOP output feedback (y and u histories)"}
# the realizations an SLS design offers (the first is the default: today's graph)
SLS_REALIZATIONS = (Realization.PATCH, Realization.WIRES, Realization.BROADCAST, Realization.PLANT_MODEL)
# the realizations of an output-feedback SLS design (section 9)
OUTFB_REALIZATIONS = (Realization.OUTPUT_FEEDBACK, Realization.IOP)
DEFAULT_REALIZATION = {Method.LQR: Realization.LQR, Method.MDESIGN: Realization.MDESIGN,
                       Method.SLS: Realization.PATCH}
SOLVERS = ("auto", "columnwise", "cvxpy")
# how locality counts hops (conventions section 2): on the undirected topology, or along the plant's couplings
# j -> i (A[i, j] != 0) as SLSpy's d-localization does
LOCALITY_GRAPHS = ("undirected", "directed")


def method_of(value, where: str = "method") -> Method:
    """`value` as a Method (a member or its string); ValueError naming `where` and the choices."""
    try:
        return Method(value)
    except ValueError:
        raise ValueError(f"{where} {value!r} is unknown; choose one of {', '.join(m.value for m in Method)}") from None


def realization_of(value, method=None, where: str = "realization") -> Realization:
    """`value` as a Realization (None: the method's default); ValueError when it is unknown or does
    not realize `method` (an SLS realization of an LQR design, say)."""
    if value is None:
        if method is None:
            raise ValueError(f"{where}: no realization given and no method to take the default from")
        return DEFAULT_REALIZATION[method_of(method)]
    try:
        real = Realization(value)
    except ValueError:
        raise ValueError(f"{where} {value!r} is unknown; choose one of "
                         f"{', '.join(r.value for r in Realization)}") from None
    if method is not None:
        allowed = SLS_REALIZATIONS + OUTFB_REALIZATIONS if method_of(method) == Method.SLS else (DEFAULT_REALIZATION[method_of(method)],)
        if real not in allowed:
            raise ValueError(f"{where} {real.value!r} does not realize a {method_of(method).value} design; "
                             f"choose one of {', '.join(r.value for r in allowed)}")
    return real
