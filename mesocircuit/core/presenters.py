"""The one registry of displays that need a layer above their class: a class asks `presenter(name)` in
its own display method and falls back to its plain display when none is registered. The application
layer (mesocircuit/__init__.py, imported before any submodule) registers them, e.g. the interactive
viewer for ``CompiledController._repr_html_``; nothing replaces a class's methods."""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["register_presenter", "presenter"]

_PRESENTERS: dict[str, Callable] = {}


def register_presenter(name: str, function: Callable) -> None:
    """Register `function` (the object -> its display) under `name`, e.g.
    "CompiledController._repr_html_"; registering a name again replaces it.

    Parameters
    ----------
    name : str
        The class and display method the presenter serves.
    function : callable
        Takes the object, returns what the display method returns.

    Examples
    --------
    >>> from mesocircuit.core.presenters import presenter, register_presenter
    >>> register_presenter("Example._repr_html_", lambda obj: f"<b>{obj}</b>")
    >>> presenter("Example._repr_html_")(1)
    '<b>1</b>'
    """
    _PRESENTERS[name] = function


def presenter(name: str) -> Callable | None:
    """The presenter registered under `name`, or None (the class shows its plain display).

    Examples
    --------
    >>> from mesocircuit.core.presenters import presenter
    >>> presenter("Nobody._repr_html_") is None
    True
    """
    return _PRESENTERS.get(name)
