"""What a file is, when a command that reads graph JSON was handed something else (a report, the
.npz maps, a drawing, a spec): `not_a_graph(path)` names it so the error can say what to pass instead.
It reads the first 64 KiB (a JSON document not led by its schema key is parsed whole up to 64 MiB), and
never a device or a pipe: the graph reader judges the rest, within its own bounds."""

from __future__ import annotations

import re
import stat
from pathlib import Path

__all__ = ["not_a_graph"]

_HEAD = 1 << 16
_WHOLE_JSON = 64 << 20   # a JSON document without the schema first is parsed whole up to this size
# what write_graph_json puts first: the schema key (so a big graph is known from its head alone)
_SCHEMA_FIRST = re.compile(r'\A\s*\{\s*"schema"\s*:\s*"([^"\\]*)"')


def not_a_graph(path: Path) -> str | None:
    """What a file handed to `check` is when it is plainly not a graph JSON (None: let the reader judge)."""
    import json

    if path.is_dir():
        return "a folder"
    try:
        if not stat.S_ISREG(path.stat().st_mode):
            return None   # a device or a pipe: the reader refuses it without reading
        with open(path, "rb") as fh:
            head = fh.read(_HEAD + 1)
    except (OSError, ValueError):
        return None   # missing or unreadable: the reader says so
    whole = len(head) <= _HEAD
    head = head[:_HEAD]
    if head.startswith(b"PK\x03\x04"):
        return ("a NumPy .npz archive (the maps R, M that 'compile --maps' writes)" if path.suffix == ".npz"
                else "a zip archive")
    for magic, name in ((b"\x93NUMPY", "a NumPy .npy array"), (b"\x89PNG", "a PNG image"), (b"%PDF", "a PDF"),
                        (b"MATLAB", "a MATLAB .mat file")):
        if head.startswith(magic):
            return name
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if whole or exc.start < len(head) - 4:   # not merely a character cut at the 64 KiB mark
            return "a binary file"
        text = head[:exc.start].decode("utf-8")
    stripped = text.lstrip()
    if stripped.startswith(("<svg", "<?xml")):
        return "an SVG drawing (what 'compile --svg' writes)"
    if stripped.startswith(("digraph", "graph", "strict")):
        return "a DOT drawing (what 'compile --dot' writes)"
    if stripped[:1] in ("{", "["):
        first = _SCHEMA_FIRST.match(text)
        if first:
            schema = first.group(1)
        else:
            try:
                if not whole:
                    if path.stat().st_size > _WHOLE_JSON:
                        return None   # too big to sniff whole: the graph reader says what is wrong
                    text = path.read_text(encoding="utf-8")
                data = json.loads(text)
            except (ValueError, RecursionError, OSError):
                return None
            schema = data.get("schema") if isinstance(data, dict) else None
        if isinstance(schema, str) and schema.startswith("mesocircuit.report/"):
            return "a mesocircuit report (what 'compile --json' writes)"
        if not isinstance(schema, str) or not schema.startswith("mesocircuit.graph/"):
            return "a JSON document without a mesocircuit graph schema"
        return None
    import tomllib

    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        if not whole:
            return None
        return "a text file that is neither JSON nor TOML"
    except RecursionError:
        return "a text file that is neither JSON nor TOML"
    return "a spec file (TOML)"
