"""The example spec files and scripts that ship inside the package (the repository's examples/
folder is a link to this one), found with importlib.resources so that they work from an installed
wheel as well as from a checkout: `example_path("paper_ring")` (or "paper_ring.toml"), and on the
command line every spec argument takes a shipped example by name (`mesocircuit compile paper_ring`;
`mesocircuit examples` lists them). Run `python -m mesocircuit.examples.paper_ring` to draw the
paper's figures. Each spec's first comment line is its one-line description."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["example_path", "example_names", "example_data_names", "example_descriptions", "resolve_spec_path"]

# what example_path finds by its full name: the specs, and the data files they or the README use
_DATA_SUFFIXES = (".toml", ".csv", ".npz")


def example_names() -> list[str]:
    """The spec files shipped with the package (e.g. ['paper_ring.toml', 'swing_grid.toml'])."""
    return sorted(p.name for p in resources.files(__name__).iterdir() if p.name.endswith(".toml"))


def example_descriptions() -> dict[str, str]:
    """Example name (without .toml) -> its one-line description (the spec's first comment line)."""
    out = {}
    for name in example_names():
        text = (resources.files(__name__) / name).read_text(encoding="utf-8")
        first = next((line.lstrip("#").strip() for line in text.splitlines() if line.startswith("#")), "")
        out[name[:-len(".toml")]] = first
    return out


def example_path(name: str = "paper_ring.toml") -> Path:
    """The file system path of an example spec (or data file) shipped with the package.

    ``mesocircuit examples`` lists them; every command also takes an example by name.

    Parameters
    ----------
    name : str, default "paper_ring.toml"
        An example spec's name with or without ".toml" (e.g. "paper_ring"), or a shipped data
        file's full name (e.g. "paper_ring_edges.csv").

    Returns
    -------
    pathlib.Path
        The shipped file (inside the installed package).

    Raises
    ------
    TypeError
        `name` is not a str.
    InputError
        No shipped example has that name; the message lists those that do.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> mc.example_path("paper_ring").name
    'paper_ring.toml'
    >>> mc.example_path("paper_ring").is_file()
    True
    """
    from mesocircuit.core.errors import InputError

    if not isinstance(name, str):
        raise TypeError(f"example_path needs the example's name as a str, got {type(name).__name__}")
    file = name if name.endswith(_DATA_SUFFIXES) else f"{name}.toml"
    item = resources.files(__name__) / file
    if "/" in file or "\\" in file or not item.is_file():
        names = ", ".join(n[:-len(".toml")] for n in example_names())
        raise InputError(f"there is no example spec named {name!r}; the package ships {names} "
                         f"('mesocircuit examples' lists them, and their data files)")
    return Path(str(item))


def example_data_names() -> list[str]:
    """The data files shipped beside the specs (e.g. 'paper_ring_edges.csv', 'swing_grid.npz')."""
    return sorted(p.name for p in resources.files(__name__).iterdir() if p.name.endswith(_DATA_SUFFIXES[1:]))


def resolve_spec_path(text) -> Path:
    """A spec argument as the command line reads it: a file that exists wins; otherwise a shipped
    example's name ("paper_ring" or "paper_ring.toml"); otherwise the path as given (reading it then
    says it does not exist, and names the shipped examples)."""
    path = Path(text)
    if path.exists() or path.parent != Path("."):
        return path
    file = path.name if path.name.endswith(".toml") else f"{path.name}.toml"
    if file in example_names():
        return example_path(file)
    return path
