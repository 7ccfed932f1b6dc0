"""The temporary files a set of outputs makes beside its targets (atomic.py): their names (the
package's tag, this host's tag, the writer's pid and the set's token, so that only a journal that
names one can make it removed), and the file-descriptor flags they are opened with."""

from __future__ import annotations

import contextlib
import os
import socket
import zlib

__all__ = ["TEMP_TAG", "DIR_FLAGS", "NOFOLLOW", "host_tag", "entry_name", "fsync_fd"]

TEMP_TAG = "mesocircuit"
_NAME_KEEP = 80  # characters of the target's name kept in a temporary name (file names stop at 255 bytes)
DIR_FLAGS = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)
NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def host_tag() -> str:
    """This host's tag in the temporary names (a CRC of its name, 8 hex digits)."""
    # a pid means nothing on another machine sharing the folder (NFS): only our host's files are judged
    return f"{zlib.crc32(socket.gethostname().encode()) & 0xFFFFFFFF:08x}"


def entry_name(target: str, stem: str, i: int, what: str) -> str:
    """The name of the set `stem`'s file number `i` beside `target`: its staged copy (`what` "tmp") or
    the kept old file ("old")."""
    return f".{target[:_NAME_KEEP]}{stem}-{i}.{what}.tmp"


def fsync_fd(fd: int) -> None:
    """fsync `fd`, where the system allows it (some file systems refuse it on folders)."""
    with contextlib.suppress(OSError):
        os.fsync(fd)
