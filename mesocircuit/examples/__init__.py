"""The example spec files and scripts that ship inside the package (the repository's examples/
folder is a link to this one), found with importlib.resources so that they work from an installed
wheel as well as from a checkout: `example_path("paper_ring.toml")`, or run
`python -m mesocircuit.examples.paper_ring` to draw the paper's figures."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["example_path", "example_names"]


def example_names() -> list[str]:
    """The spec files shipped with the package (e.g. ['paper_ring.toml'])."""
    return sorted(p.name for p in resources.files(__name__).iterdir() if p.name.endswith(".toml"))


def example_path(name: str = "paper_ring.toml") -> Path:
    """The file system path of a shipped example; a name that is not one of them is an InputError
    that lists those that are."""
    from mesocircuit.errors import InputError

    item = resources.files(__name__) / name
    if not name.endswith(".toml") or not item.is_file():
        raise InputError(f"there is no example spec named {name!r}; the package ships {example_names()}")
    return Path(str(item))
