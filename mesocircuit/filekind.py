"""What a file is, when a command that reads graph JSON was handed something else (a report, the
.npz maps, a drawing, a spec): `not_a_graph(path)` names it so the error can say what to pass instead."""

from __future__ import annotations

from pathlib import Path

__all__ = ["not_a_graph"]


def not_a_graph(path: Path) -> str | None:
    """What a file handed to `check` is when it is plainly not a graph JSON (None: let the reader judge)."""
    import json

    if path.is_dir():
        return "a folder"
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError:
        return None   # missing or unreadable: the reader says so
    if head.startswith(b"PK\x03\x04"):
        return ("a NumPy .npz archive (the maps R, M that 'compile --maps' writes)" if path.suffix == ".npz"
                else "a zip archive")
    for magic, name in ((b"\x93NUMPY", "a NumPy .npy array"), (b"\x89PNG", "a PNG image"), (b"%PDF", "a PDF"),
                        (b"MATLAB", "a MATLAB .mat file")):
        if head.startswith(magic):
            return name
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return "a binary file"
    stripped = text.lstrip()
    if stripped.startswith(("<svg", "<?xml")):
        return "an SVG drawing (what 'compile --svg' writes)"
    if stripped.startswith(("digraph", "graph", "strict")):
        return "a DOT drawing (what 'compile --dot' writes)"
    if stripped[:1] in ("{", "["):
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (ValueError, OSError):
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
        return "a text file that is neither JSON nor TOML"
    return "a spec file (TOML)"
