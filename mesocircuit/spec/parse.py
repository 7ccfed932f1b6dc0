"""Reading spec text: TOML syntax, then the layout (known tables, known keys, each in its table), then
`build.build` checks the values. Every refusal is a SpecError naming the key and its line."""

from __future__ import annotations

import tomllib
from pathlib import Path

from mesocircuit.errors import SpecError
from mesocircuit.spec.build import Spec, build
from mesocircuit.spec.locate import Locator, syntax_error
from mesocircuit.spec.schema import SCHEMA, TABLES, keys_of
from mesocircuit.spec.values import close_match, show

__all__ = ["parse_spec", "load_spec"]


def parse_spec(text: str, source: str = "<string>") -> Spec:
    """Parse spec text (TOML). Raises SpecError naming the key and line of the first problem."""
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise SpecError(f"{source} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    if not isinstance(text, str):
        raise SpecError(f"parse_spec needs the spec text as a string, got {type(text).__name__}")
    locator = Locator(text)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise syntax_error(exc, text, locator, source) from None
    _check_layout(data, locator, source)
    if "plant" not in data:
        raise SpecError(f"{source} has no [plant] table; add one, e.g. [plant] kind = \"ring\"", key="plant")
    return build(data, source, locator, given_by={})


def load_spec(path) -> Spec:
    """Read and parse a spec file (UTF-8 TOML)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        hint = ""
        if isinstance(exc, FileNotFoundError):
            from mesocircuit.examples import example_names

            hint = (f"; the package ships the example specs {', '.join(n[:-5] for n in example_names())}, which "
                    f"every command takes by name (e.g. 'mesocircuit compile paper_ring')")
        raise SpecError(f"cannot read spec file {path}: {exc.strerror or exc}{hint}") from None
    return parse_spec(raw, source=str(path))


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
