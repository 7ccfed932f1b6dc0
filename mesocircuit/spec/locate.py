"""Where a key sits in the spec text: line numbers of table headers and `key =` lines, found by a small
scanner (tomllib reports values, not positions), and TOML syntax errors turned into a SpecError with
the line and, where one is written on it, the key."""

from __future__ import annotations

import re
import tomllib

from mesocircuit.core.errors import SpecError

__all__ = ["Locator", "syntax_error"]

_BARE = r"[A-Za-z0-9_-]+"
_QUOTED = r"\"(?:[^\"\\]|\\.)*\"|'[^']*'"
_KEY_PART = rf"(?:{_BARE}|{_QUOTED})"
_DOTTED = rf"{_KEY_PART}(?:\s*\.\s*{_KEY_PART})*"
_HEADER_RE = re.compile(rf"^\s*\[\[?\s*({_DOTTED})\s*\]\]?\s*(#.*)?$")
_KEY_RE = re.compile(rf"^\s*({_DOTTED})\s*=")


def _split_dotted(dotted: str) -> list[str]:
    parts = re.findall(rf"{_BARE}|{_QUOTED}", dotted)
    return [p[1:-1] if p[:1] in "\"'" else p for p in parts]


class Locator:
    """Line numbers (1-based) of table headers and `key =` lines, found by scanning the text.

    Lines inside a multi-line array (e.g. an edge list) are skipped, so `[0, 1]` is not a header."""

    def __init__(self, text: str):
        self.lines = text.splitlines()
        self.keys: dict[tuple[str, str], int] = {}
        self.headers: dict[str, int] = {}
        self.by_line: dict[int, str] = {}
        table = ""
        depth = 0
        for number, line in enumerate(self.lines, start=1):
            code = _strip_comment(line)
            if depth > 0:
                depth = max(0, depth + _bracket_balance(code))
                continue
            header = _HEADER_RE.match(line)
            if header and "=" not in code:
                table = ".".join(_split_dotted(header.group(1)))
                self.headers.setdefault(table, number)
                continue
            match = _KEY_RE.match(code)
            if match:
                parts = _split_dotted(match.group(1))
                full = ".".join([table] + parts if table else parts)
                owner, _, key = full.rpartition(".")
                self.keys.setdefault((owner, key), number)
                self.by_line[number] = full
                depth = max(0, _bracket_balance(code[match.end():]))

    def key_line(self, table: str, key: str) -> int | None:
        return self.keys.get((table, key))

    def table_line(self, table: str) -> int | None:
        return self.headers.get(table)

    def key_on_line(self, number: int) -> str | None:
        """The dotted key written on line `number`, qualified by its table (for syntax errors)."""
        return self.by_line.get(number)


def _strip_comment(line: str) -> str:
    out, quote = [], None
    for ch in line:
        if quote:
            out.append(ch)
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
            out.append(ch)
        elif ch == "#":
            break
        else:
            out.append(ch)
    return "".join(out)


def _bracket_balance(code: str) -> int:
    balance, quote = 0, None
    for ch in code:
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            balance += 1
        elif ch in "]}":
            balance -= 1
    return balance


_AT_LINE = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_AT_END = re.compile(r"\s*\(at end of document\)\s*$")


def syntax_error(exc: tomllib.TOMLDecodeError, text: str, locator: Locator, source: str) -> SpecError:
    message = str(exc)
    line = column = None
    found = _AT_LINE.search(message)
    if found:
        line, column = int(found.group(1)), int(found.group(2))
        message = message[:found.start()]
    elif _AT_END.search(message):
        message = message[:_AT_END.search(message).start()]
        nonblank = [i for i, l in enumerate(locator.lines, start=1) if _strip_comment(l).strip()]
        line = nonblank[-1] if nonblank else None
    key = locator.key_on_line(line) if line is not None else None
    where = f", column {column}" if column is not None else ""
    hint = ("; strings need quotes (method = \"sls\"), booleans are true/false, lists use [ ]"
            if "Invalid value" in message else "")
    return SpecError(f"TOML syntax error in {source}{where}: {message}{hint}", key=key, line=line)
