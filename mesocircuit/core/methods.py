"""The names of the synthesis methods, of the realizations of a design and of the solvers, in one
place: synthesis/ solves them, realizations/ builds them, graph/ records them, the spec schema offers
them (these layers import nothing of each other, and `mesocircuit --help` must not load synthesis/
or numpy, so the names live here, in the standard library alone).

`Method` and `Realization` are str-valued enums: a member equals its JSON string (Method.SLS ==
"sls"), prints as it (f"{Method.SLS}" is "sls") and json.dumps writes it as it, so files and
reports keep their strings."""

from __future__ import annotations

import re
from enum import Enum

__all__ = ["LOCALITY_GRAPHS", "Method", "Realization", "METHODS", "METHOD_TITLES", "REALIZATIONS", "REALIZATION_TITLES",
           "SOLVERS", "method_of", "realization_of", "DEFAULT_REALIZATION", "PLUGIN_GROUP", "declare_realization",
           "declared_realizations", "plugin_realization_names", "realization_known"]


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

    @classmethod
    def _missing_(cls, value):
        """A name declared after import (a plugin's, or one `register`ed in a session): its member, made once."""
        if not isinstance(value, str) or value not in _DECLARED:
            return None
        member = str.__new__(cls, value)
        member._name_, member._value_ = value.upper().replace("-", "_"), value
        cls._value2member_map_[value] = member
        return member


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


# the entry point group through which other packages add realizations (realizations/plugins.py loads them)
PLUGIN_GROUP = "mesocircuit.realizations"
# realizations declared after import: name -> the Method it realizes (iterating Realization lists the built-ins only)
_DECLARED: dict = {}
_NAME = re.compile(r"[a-z][a-z0-9_-]{0,63}")


def declare_realization(value, method, title: str | None = None) -> Realization:
    """`value` as a Realization, declaring it (realizing `method`, shown as `title`) when it is a new name:
    how a realization from outside the package gets a name. ValueError for a name that is not a lower-case
    word (letters, digits, '-', '_'; at most 64 characters), or a built-in one realizing another method."""
    method = method_of(method, "the realization's method")
    try:
        real = Realization(value)
    except ValueError:
        if not isinstance(value, str) or not _NAME.fullmatch(value):
            raise ValueError(f"a realization's name must be a lower-case word (letters, digits, '-', '_', at most "
                             f"64 characters, starting with a letter), got {value!r}") from None
        _DECLARED[value] = method
        REALIZATION_TITLES[value] = title or value
        return Realization(value)
    if real.value not in _DECLARED and real not in _allowed(method):
        raise ValueError(f"realization {real.value!r} is built in and realizes another method; give yours its own "
                         f"name")
    if real.value in _DECLARED:
        _DECLARED[real.value] = method
        REALIZATION_TITLES[real.value] = title or real.value
    return real


def declared_realizations() -> dict:
    """The realizations declared after import (plugins', registered ones): name -> the Method it realizes."""
    return dict(_DECLARED)


def plugin_realization_names() -> dict:
    """The installed plugins' realization names -> the distribution declaring them ("name version"), read from
    the package metadata of the entry point group PLUGIN_GROUP (nothing is imported)."""
    from importlib import metadata

    out = {}
    for ep in metadata.entry_points(group=PLUGIN_GROUP):
        dist = getattr(ep, "dist", None)
        out.setdefault(ep.name, f"{dist.name} {dist.version}" if dist is not None else "")
    return out


def realization_known(value) -> bool:
    """Is `value` a realization's name: built in, declared in this session, or an installed plugin's?"""
    try:
        Realization(value)
        return True
    except ValueError:
        return isinstance(value, str) and value in plugin_realization_names()


def _allowed(method) -> tuple:
    """The realizations of `method`'s designs: the built-in ones, then those declared for it."""
    builtin = SLS_REALIZATIONS + OUTFB_REALIZATIONS if method == Method.SLS else (DEFAULT_REALIZATION[method],)
    return builtin + tuple(Realization(name) for name, m in _DECLARED.items() if m == method)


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
                         f"{', '.join([r.value for r in Realization] + list(_DECLARED))} (or install a package "
                         f"declaring it in the entry point group {PLUGIN_GROUP!r})") from None
    if method is not None:
        allowed = _allowed(method_of(method))
        if real not in allowed:
            raise ValueError(f"{where} {real.value!r} does not realize a {method_of(method).value} design; "
                             f"choose one of {', '.join(r.value for r in allowed)}")
    return real
