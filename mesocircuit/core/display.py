"""How the package shows text. For messages: file names (`display_path`) and excerpts of file
content (`excerpt`) come out escaped (no control characters, no terminal escapes, no newlines: a name
or a file can neither forge report lines nor retitle the terminal), and an excerpt is at most a few
dozen characters (an edge file that is a link to /etc/passwd shows no more than the start of a line).
For the result objects' own displays: the one-line summary (`one_line`, at most REPR_LIMIT
characters), the two-column HTML table (`html_table`) and the number and node formats they share."""

from __future__ import annotations

import html
import math
import os

__all__ = ["display_path", "excerpt", "EXCERPT_CHARS", "short_number", "short_nodes", "REPR_LIMIT", "one_line",
           "html_table", "json_number"]

# the most characters a result object's one-line repr has
REPR_LIMIT = 200

# the most characters of file content a message quotes
EXCERPT_CHARS = 40


def one_line(name: str, parts) -> str:
    """`name(part, part, ...)` on one line, cut to REPR_LIMIT characters with an ellipsis."""
    text = f"{name}({', '.join(str(p) for p in parts if p)})".replace("\n", " ")
    return text if len(text) <= REPR_LIMIT else text[:REPR_LIMIT - 4] + "...)"


def html_table(title: str, rows) -> str:
    """A two-column table: rows of (label, value), or (section,) to start a section."""
    out = [f'<table class="mesocircuit"><caption style="text-align:left"><b>{html.escape(title)}</b></caption>']
    for row in rows:
        if len(row) == 1:
            out.append(f'<tr><th colspan="2" style="text-align:left">{html.escape(str(row[0]))}</th></tr>')
        else:
            out.append(f'<tr><td style="text-align:left">{html.escape(str(row[0]))}</td>'
                       f'<td style="text-align:left">{html.escape(str(row[1]))}</td></tr>')
    out.append("</table>")
    return "".join(out)


def display_path(path) -> str:
    """The path as text for a message: unchanged when every character is printable, else escaped
    the way repr escapes a string (\\n, \\x1b, \\u202e, ...), without the quotes."""
    text = os.fsdecode(path) if isinstance(path, (bytes, os.PathLike)) else str(path)
    if text.isprintable():
        return text
    # undecodable bytes arrive as lone surrogates (os.fsdecode); repr shows them as \udcxx
    return repr(text)[1:-1]


def excerpt(value, limit: int = EXCERPT_CHARS) -> str:
    """A short quoted excerpt of file content: repr-style escaped, at most `limit` characters of the
    value (then '...'), so a message never carries a whole line of someone's file."""
    if isinstance(value, (bytes, bytearray)):
        value = bytes(value).decode("utf-8", errors="backslashreplace")
    text = str(value)
    cut = len(text) > limit
    shown = repr(text[:limit])
    return f"{shown}..." if cut else shown


def short_number(value, spec: str = ".4g") -> str:
    """A number as the one-line reprs and the notebook tables show it: `spec`-formatted, "n/a" for None,
    "inf" / "nan" as such."""
    if value is None:
        return "n/a"
    value = float(value)
    return format(value, spec) if math.isfinite(value) else str(value)


def short_nodes(values, limit: int = 8) -> str:
    """Node numbers as "[0, 2, 4, ...]": the first `limit`, then an ellipsis."""
    values = [int(v) for v in values]
    text = ", ".join(str(v) for v in values[:limit])
    return f"[{text}{', ...' if len(values) > limit else ''}]"


def json_number(v):
    """A plain float for JSON, or None for None and non-finite values (JSON has no inf or nan)."""
    if v is None:
        return None
    v = float(v)
    return None if not math.isfinite(v) else v
