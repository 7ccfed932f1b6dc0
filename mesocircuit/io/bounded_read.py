"""Reading a user's text file within bounds (specs, graph files, graph JSON): only a regular file
(not a device such as /dev/zero, a FIFO or a folder), and at most `limit` bytes of it: one byte
more is read to tell that the file is larger, so a hostile file costs at most limit + 1 bytes of
memory and is refused before anything parses it."""

from __future__ import annotations

import os
import stat

from mesocircuit.core.display import display_path
from mesocircuit.core.errors import InputError

__all__ = ["read_bounded"]


def _what_it_is(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a pipe (FIFO)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def read_bounded(path, limit: int, what: str, advice: str = "") -> bytes:
    """The bytes of the regular file `path`, at most `limit` of them; InputError (one line naming
    the file as `what`, e.g. "spec file") when it is missing, not a regular file, unreadable or larger.
    `advice` ends the size message (what to do instead)."""
    shown = display_path(path)
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer; regular files ignore the flag
        fd = os.open(os.fspath(path), os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise InputError(f"cannot read {what} {shown}: it does not exist") from None
    except IsADirectoryError:
        raise InputError(f"{what} {shown} is a folder, not a file") from None
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise InputError(f"cannot read {what} {shown}: {reason}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise InputError(f"{what} {shown} is {_what_it_is(info.st_mode)}, not a regular file; give a file")
        if info.st_size > limit:
            raise InputError(_too_large(what, shown, f"{info.st_size:,} bytes", limit, advice))
        chunks, left = [], limit + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 24))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except OSError as exc:
        raise InputError(f"cannot read {what} {shown}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > limit:   # it grew while being read
        raise InputError(_too_large(what, shown, f"more than {limit:,} bytes", limit, advice))
    return data


def _too_large(what: str, shown: str, size: str, limit: int, advice: str) -> str:
    tail = f"; {advice}" if advice else ""
    return f"{what} {shown} holds {size}, more than the {limit:,}-byte limit for {what}s (refused unparsed){tail}"
