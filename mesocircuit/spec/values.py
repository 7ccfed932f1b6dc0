"""The value types of spec keys: how a TOML value (or a command-line string) is checked and converted.

Each type knows only the value and the key's name; a problem is raised as `KeyProblem(message)`, which
the builder turns into a SpecError for the key it was checking (so no message is ever parsed to find
out which key failed). Standard library only: imported by `mesocircuit --help`.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from pathlib import Path

__all__ = ["KeyProblem", "ValueType", "Integer", "Number", "Boolean", "Word", "Hops", "Speed", "AutoBoolean",
           "Address", "Weight", "Actuated", "Edges", "FilePath", "show", "close_match", "toml_literal",
           "check_64_bits"]

# TOML integers are 64-bit; tomllib still hands over larger ones, which overflow any float conversion
INT_LIMIT = 2**63


class KeyProblem(Exception):
    """A value the key's type refuses; the message reads as a sentence about the key."""


def show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def close_match(word: str, known) -> str:
    match = difflib.get_close_matches(word, list(known), n=1)
    return f" (did you mean '{match[0]}'?)" if match else ""


def toml_literal(text: str):
    """A command-line string read as a TOML value (2, 1.5, true, [1, 2], inf); any other text stays text."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, KeyError):
        return text


def _numpy_scalar_kind(value) -> str:
    dtype = getattr(value, "dtype", None)
    return dtype.kind if dtype is not None and getattr(value, "ndim", 1) == 0 else ""


def _is_int(value) -> bool:
    if isinstance(value, bool):
        return False
    return isinstance(value, int) or _numpy_scalar_kind(value) in ("i", "u")


def _is_number(value) -> bool:
    if isinstance(value, bool):
        return False
    return isinstance(value, (int, float)) or _numpy_scalar_kind(value) in ("i", "u", "f")


def check_64_bits(name: str, value) -> None:
    """Refuse integers beyond TOML's 64 bits anywhere in a value (nested lists included)."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, (list, tuple)):
            stack.extend(item)
        elif isinstance(item, int) and not isinstance(item, bool) and not -INT_LIMIT <= item < INT_LIMIT:
            raise KeyProblem(f"{name} = {show(item)} is beyond the 64-bit integers TOML allows; use a sensible size")


class ValueType:
    """How values of one kind are read. `doc` describes them in the parameter table."""

    doc = "value"

    def read(self, name: str, value):
        return value

    def from_text(self, text: str):
        """A command-line (or --vary) string as the value a TOML file would hold."""
        return toml_literal(text.strip())


class Integer(ValueType):
    def __init__(self, doc: str = "integer"):
        self.doc = doc

    def read(self, name, value):
        if not _is_int(value):
            hint = f"; write {int(value)}" if isinstance(value, float) and value.is_integer() else ""
            raise KeyProblem(f"{name} must be an integer, got {show(value)}{hint}")
        return int(value)


class Number(ValueType):
    def __init__(self, doc: str = "number", finite: bool = False):
        self.doc, self.finite = doc, finite

    def read(self, name, value):
        if not _is_number(value):
            raise KeyProblem(f"{name} must be a number, got {show(value)}")
        if self.finite and not math.isfinite(value):
            raise KeyProblem(f"{name} must be finite, got {value}")
        return float(value) if self.finite else value


class Boolean(ValueType):
    doc = "true / false"

    def read(self, name, value):
        if not (isinstance(value, bool) or type(value).__name__ == "bool_"):
            raise KeyProblem(f"{name} must be true or false, got {show(value)}")
        return bool(value)

    def from_text(self, text):
        return toml_literal(text.strip().lower())


class Word(ValueType):
    """A string, compared in lower case; `checked` refuses words outside `options` here (otherwise the
    library's own check does)."""

    def __init__(self, options: tuple[str, ...], checked: bool = False):
        self.options, self.checked = tuple(options), checked
        self.doc = " / ".join(f'"{o}"' for o in options)

    def read(self, name, value):
        words = ", ".join(repr(o) for o in self.options)
        if not isinstance(value, str):
            if self.checked:
                raise KeyProblem(f"{name} must be one of {words}, got {show(value)}")
            raise KeyProblem(f"{name} must be a string, got {show(value)}")
        word = value.strip().lower()
        if self.checked and word not in self.options:
            raise KeyProblem(f"{name} must be one of {words}, got {show(value)}{close_match(word, self.options)}")
        hint = "" if word in self.options else close_match(word, self.options)
        if hint:  # a near miss ('slss'): say which word was meant; other words the library's check explains
            raise KeyProblem(f"{name} {show(value)} is unknown{hint}; choose one of {', '.join(self.options)}")
        return word

    def from_text(self, text):
        return text


_UNBOUNDED = ("none", "inf", "infinite")


class Hops(ValueType):
    """A hop count, or "none" for no bound (None)."""

    doc = 'integer, or "none"'

    def read(self, name, value):
        if isinstance(value, str) and value.strip().lower() in _UNBOUNDED:
            return None
        if isinstance(value, float) and math.isinf(value) and value > 0:
            return None
        if not _is_int(value):
            hint = f"; write {int(value)}" if isinstance(value, float) and value.is_integer() else ""
            raise KeyProblem(f"{name} must be an integer number of hops or \"none\", got {show(value)}{hint}")
        return int(value)


class Speed(ValueType):
    """Hops per step, or "inf" for instantaneous (None)."""

    doc = 'number, or "inf"'

    def read(self, name, value):
        if isinstance(value, str) and value.strip().lower() in _UNBOUNDED:
            return None
        if not _is_number(value):
            raise KeyProblem(f"{name} must be a number of hops per step or \"inf\", got {show(value)}")
        return None if math.isinf(value) and value > 0 else value


class AutoBoolean(ValueType):
    doc = 'true / false / "auto"'

    def read(self, name, value):
        if isinstance(value, str) and value.strip().lower() == "auto":
            return None
        if not (isinstance(value, bool) or type(value).__name__ == "bool_"):
            raise KeyProblem(f"{name} must be true, false or \"auto\", got {show(value)}")
        return bool(value)

    def from_text(self, text):
        return toml_literal(text.strip().lower())


class Address(ValueType):
    doc = "string tcp://HOST:PORT"

    def read(self, name, value):
        if not isinstance(value, str):
            raise KeyProblem(f"{name} must be a Dask address string such as \"tcp://127.0.0.1:8786\", "
                             f"got {show(value)}")
        return value

    def from_text(self, text):
        return text


class Weight(ValueType):
    """A number (times I), a list (the diagonal) or a list of rows (a matrix); arrays pass through."""

    doc = "number, diagonal list or matrix rows"

    def read(self, name, value):
        import numpy as np

        wrong = f"{name} must be a number, a list (the diagonal) or a list of rows, got {show(value)}"
        if isinstance(value, bool):
            raise KeyProblem(wrong)
        if _is_number(value):
            return float(value)
        if isinstance(value, np.ndarray) or (hasattr(value, "toarray") and hasattr(value, "shape")):
            return value
        if not isinstance(value, (list, tuple)):
            raise KeyProblem(wrong)
        flat = [v for row in value for v in (row if isinstance(row, (list, tuple)) else [row])]
        if not value or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in flat):
            raise KeyProblem(f"{name} must be a number, a list of numbers (the diagonal) or a list of "
                             f"equal-length rows of numbers, got {show(value)}")
        nested = [isinstance(row, (list, tuple)) for row in value]
        if any(nested) and not all(nested):
            raise KeyProblem(f"{name} mixes numbers and rows; give a diagonal list or a matrix")
        if all(nested) and len({len(row) for row in value}) != 1:
            raise KeyProblem(f"{name} has rows of different lengths; a matrix needs equal rows")
        arr = np.asarray(value, dtype=float)
        return np.diag(arr) if arr.ndim == 1 else arr


class Actuated(ValueType):
    """"all", "even", "odd" or a list of node indices; the range is checked against the plant."""

    doc = '"all" / "even" / "odd" / list of nodes'

    def read(self, name, value):
        if isinstance(value, str):
            return value
        if isinstance(value, (list, tuple)) and all(_is_int(v) for v in value):
            return list(value)
        if hasattr(value, "dtype") and getattr(value, "ndim", 0) == 1 and value.dtype.kind in "iu":
            return [int(v) for v in value]
        raise KeyProblem(f"{name} must be \"all\", \"even\", \"odd\" or a list of 0-based node indices such "
                         f"as [0, 2, 4], got {show(value)}")

    def from_text(self, text):
        tokens = text.replace(",", " ").split()
        if tokens and all(re.fullmatch(r"[+-]?\d+", t) for t in tokens):
            return [int(t) for t in tokens]
        literal = toml_literal(text.strip())
        return literal if isinstance(literal, list) else text


class Edges(ValueType):
    """A list of [i, j] or [i, j, weight]; each entry is checked when the graph is built."""

    doc = "list of [i, j] or [i, j, weight]"

    def read(self, name, value):
        if isinstance(value, (str, Path)) and str(value).strip():
            return Path(value)  # an edge file, read as edges_file is
        if not isinstance(value, (list, tuple)):
            raise KeyProblem(f"{name} must be a list of [i, j] or [i, j, weight] entries (or the path of an edge "
                             f"file), got {show(value)}")
        return list(value)

    def from_text(self, text):
        """TOML ([[0, 1], [1, 2, 0.5]]), the short form 0-1,1-2:0.5, or the path of an edge file."""
        short = re.fullmatch(r"\s*\d+\s*-\s*\d+(\s*:\s*[^,\s]+)?(\s*,\s*\d+\s*-\s*\d+(\s*:\s*[^,\s]+)?)*\s*", text)
        if not short:
            if not text.strip().startswith("["):
                return text.strip()
            return toml_literal(text.strip())
        edges = []
        for item in text.split(","):
            pair, _, weight = item.partition(":")
            i, j = (int(v) for v in pair.split("-"))
            edges.append([i, j] if not weight else [i, j, toml_literal(weight.strip())])
        return edges


class FilePath(ValueType):
    doc = "file path"

    def read(self, name, value):
        if not isinstance(value, (str, Path)) or not str(value).strip():
            raise KeyProblem(f"{name} must be a file path (a non-empty string), got {show(value)}")
        return Path(value)

    def from_text(self, text):
        return text
