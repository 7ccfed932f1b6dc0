"""Realizations from other packages, found through the entry point group `mesocircuit.realizations`
(core.methods.PLUGIN_GROUP). A distribution declares, in its pyproject.toml,

    [project.entry-points."mesocircuit.realizations"]
    split-lines = "mypkg.lines:SplitLines"

naming a RealizationBase subclass, an instance of one, or a module whose import calls `register`; the
entry point's name is the realization's name. Nothing is imported until the registry is asked for a
name it does not know (`load_plugin`), so `mesocircuit --help` stays cheap; listings read the names
from the package metadata alone (core.methods.plugin_realization_names)."""

from __future__ import annotations

import types
from importlib import metadata

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import PLUGIN_GROUP

__all__ = ["load_plugin", "plugin_entry_points"]

# the entry points imported in this process -> the error they gave (None: registered); each is imported once
_TRIED: dict = {}


def plugin_entry_points(name: str | None = None) -> tuple:
    """The installed entry points of PLUGIN_GROUP (those called `name`, when given), from the metadata."""
    eps = metadata.entry_points(group=PLUGIN_GROUP)
    return tuple(ep for ep in eps if name is None or ep.name == name)


def load_plugin(name, register, kind, registered) -> bool:
    """Import the installed entry points called `name` and register what they name: a `kind` subclass
    (instantiated), a `kind` instance (both through `register`), or a module (its import registers).
    `registered()` gives the names registered so far. Returns whether an entry point of that name exists.

    Raises
    ------
    InputError
        Naming the entry point and its distribution: it failed to import (with the cause), it named
        something that is not a realization, or it registered no realization of its own name.
    """
    found = plugin_entry_points(str(name))
    for ep in found:
        key = (ep.name, ep.value)
        if key not in _TRIED:
            try:
                _load_entry_point(ep, register, kind, registered)
                _TRIED[key] = None
            except InputError as exc:
                _TRIED[key] = exc
        if _TRIED[key] is not None:
            raise _TRIED[key]
    return bool(found)


def _load_entry_point(ep, register, kind, registered) -> None:
    """Import one entry point and register what it names (load_plugin's InputErrors)."""
    dist = getattr(ep, "dist", None)
    where = (f"the realization plugin {ep.name} = {ep.value!r} (entry point group {PLUGIN_GROUP!r}"
             f"{f', distribution {dist.name} {dist.version}' if dist is not None else ''})")
    try:
        obj = ep.load()
    except Exception as exc:   # whatever the plugin's import raised: say which plugin, and why
        raise InputError(f"{where} failed to import: {type(exc).__name__}: {exc}; fix or uninstall that "
                         f"package") from exc
    if isinstance(obj, type) and issubclass(obj, kind):
        try:
            obj = obj()
        except Exception as exc:
            raise InputError(f"{where}: its class cannot be instantiated without arguments: "
                             f"{type(exc).__name__}: {exc}") from exc
    if isinstance(obj, kind):
        if str(obj.name) != ep.name:
            raise InputError(f"{where} names a realization called {str(obj.name)!r}; an entry point's name is "
                             f"its realization's name: set name = {ep.name!r} on the class")
        try:
            register(obj)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{where} cannot be registered: {exc}") from exc
    elif not isinstance(obj, types.ModuleType):
        raise InputError(f"{where} names a {type(obj).__name__}, not a realization; point it at a subclass of "
                         f"mesocircuit.realizations.RealizationBase, an instance of one, or a module whose "
                         f"import calls mesocircuit.realizations.register")
    if ep.name not in registered():
        raise InputError(f"{where} was imported but registered no realization called {ep.name!r}; register one "
                         f"of that name (register(MyRealization()) with name = {ep.name!r})")
