"""Reading spec text: TOML syntax, then the layout (known tables, known keys, each in its table), then
`build.build` checks the values. Every refusal is a SpecError naming the key and its line.

A spec file is read only if it is a regular file of at most MAX_SPEC_BYTES (16 MiB: an inline edge
list of some 10^6 edges; larger topologies belong in an edges_file), so `/dev/zero` or a huge file
is refused before it is parsed. A UTF-8 byte-order mark (what some Windows editors write first) is
accepted and stripped; TOML nested deeper than the parser can follow is refused naming the line."""

from __future__ import annotations

import tomllib
from pathlib import Path

from mesocircuit.io.bounded_read import read_bounded
from mesocircuit.core.display import display_path
from mesocircuit.core.errors import InputError, SpecError
from mesocircuit.spec.build import Spec, build
from mesocircuit.spec.locate import Locator, syntax_error
from mesocircuit.spec.schema import SCHEMA, TABLES, keys_of
from mesocircuit.spec.values import close_match, show

__all__ = ["parse_spec", "load_spec", "MAX_SPEC_BYTES"]

MAX_SPEC_BYTES = 16 * 2**20
_BOM = "\ufeff"


def parse_spec(text: str, source: str = "<string>") -> Spec:
    """Parse spec text (TOML). Raises SpecError naming the key and line of the first problem."""
    shown = display_path(source)
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise SpecError(f"{shown} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    if not isinstance(text, str):
        raise SpecError(f"parse_spec needs the spec text as a string, got {type(text).__name__}")
    if text.startswith(_BOM):   # a byte-order mark is not TOML, but it says nothing either: drop it
        text = text[len(_BOM):]
    locator = Locator(text)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise syntax_error(exc, text, locator, shown) from None
    except RecursionError:
        line = _deepest_line(text)
        raise SpecError(f"{shown} nests arrays or tables too deeply for the TOML parser; a spec needs at most a "
                        f"list of lists (edges = [[0, 1], ...])", line=line) from None
    _check_layout(data, locator, shown)
    if "plant" not in data:
        raise SpecError(f"{shown} has no [plant] table; add one, e.g. [plant] kind = \"ring\"", key="plant")
    return build(data, source, locator, given_by={})


def load_spec(path) -> Spec:
    """Read, parse and check a spec file: the plant, the problem, the settings and the outputs.

    A spec is a UTF-8 TOML file of at most 16 MiB, a regular file; every key is checked (type and
    range) before anything is built, and paths it names resolve inside the spec's own folder.
    `example_path` gives the path of a shipped example.

    Parameters
    ----------
    path : str or pathlib.Path
        The spec file.

    Returns
    -------
    Spec
        The validated spec: ``plant``, ``problem`` (a SynthesisProblem), ``settings`` (RunSettings),
        ``compile_tol``, ``outputs`` and ``source``; ``with_overrides(**options)`` and
        ``with_values(...)`` give changed copies.

    Raises
    ------
    TypeError
        `path` is not a str or path-like.
    SpecError
        A file that is missing, too large, not UTF-8 TOML, or with a key that is unknown, of the
        wrong type or out of range; the message names the key and its line. (SpecError is an
        InputError.)

    Examples
    --------
    >>> import mesocircuit as mc
    >>> spec = mc.load_spec(mc.example_path("paper_ring.toml"))
    >>> spec.plant.name, str(spec.problem.method), spec.problem.horizon, spec.problem.locality
    ('ring8', 'sls', 20, 2)
    >>> spec.with_overrides(locality=1).problem.locality
    1
    """
    path = Path(path)
    try:
        raw = read_bounded(path, MAX_SPEC_BYTES, "spec file",
                           "give a large topology as an edges_file (CSV, GraphML) or the plant as a .npz file")
    except InputError as exc:
        hint = ""
        if not path.exists():
            from mesocircuit.examples import example_names

            hint = (f"; the package ships the example specs {', '.join(n[:-5] for n in example_names())}, which "
                    f"every command takes by name (e.g. 'mesocircuit compile paper_ring')")
        raise SpecError(f"{exc}{hint}") from None
    return parse_spec(raw, source=str(path))


def _deepest_line(text: str) -> int | None:
    """The first line on which bracket nesting is deepest (where a too-deep document goes wrong)."""
    depth = best = 0
    best_line = None
    for number, line in enumerate(text.splitlines(), start=1):
        for ch in line:
            depth += (ch in "[{") - (ch in "]}")
            if depth > best:
                best, best_line = depth, number
    return best_line


def _check_layout(data: dict, locator: Locator, source: str) -> None:
    tables = ", ".join(f"[{t}]" for t in TABLES)
    for name, value in data.items():
        if name not in TABLES:
            if not isinstance(value, dict):
                home = [k.table for k in SCHEMA if k.name == name]
                hint = f"; put it under [{home[0]}]" if home else ""
                raise SpecError(f"key '{name}' sits outside any table{hint} (the tables are {tables})",
                                key=name, line=locator.key_line("", name))
            raise SpecError(f"unknown table [{name}] in {source}{close_match(name, TABLES)}; the tables are "
                            f"{tables}", key=name, line=locator.table_line(name) or locator.key_line("", name))
        if not isinstance(value, dict):
            raise SpecError(f"'{name}' must be a table ([{name}] followed by key = value lines), got {show(value)}",
                            key=name, line=locator.key_line("", name))
        allowed = [k.name for k in keys_of(name)]
        for key in value:
            if key not in allowed:
                raise SpecError(f"unknown key '{key}' in [{name}]{close_match(key, allowed)}; allowed keys: "
                                f"{', '.join(allowed)}", key=f"{name}.{key}",
                                line=locator.key_line(name, key) or locator.table_line(f"{name}.{key}"))
