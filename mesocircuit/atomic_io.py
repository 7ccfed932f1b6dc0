"""Atomic file output for every writer in the package (CLI, figures, DOT/SVG and JSON exports):
paths are checked before any work, and a file is either the old one or the complete new one."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

from mesocircuit.errors import InputError

__all__ = ["check_output_path", "atomic_write", "atomic_write_all"]


def check_output_path(path, what: str | None = None) -> Path:
    """Refuse, before any work, an output path that cannot be written: a name with a NUL byte, an
    existing folder, a missing or unwritable parent folder. `what` names the option (e.g. "--json")."""
    label = f"{str(path)!r} ({what})" if what else repr(str(path))
    if "\x00" in str(path):
        raise InputError(f"cannot write {label}: the path contains a NUL byte; give a plain file name")
    path = Path(path)
    if not path.name or path.is_dir():
        raise InputError(f"cannot write {label}: it is a folder; give a file name inside it")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {label}: the folder {folder} does not exist; create it first")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"cannot write {label}: the folder {folder} is not writable")
    return path


def atomic_write(path, data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and os.replace, so the
    target is either the old file or the complete new one; the temporary file never outlives a failure."""
    return atomic_write_all({path: data})[0]


def atomic_write_all(payloads: Mapping) -> list[Path]:
    """Write several files as one step: every payload goes to a temporary file in its target's
    folder first, and only when all of them are complete are they moved into place (os.replace).
    A failure before that leaves no target touched and no temporary file behind. OSErrors become
    InputError naming the path."""
    paths = [check_output_path(p) for p in payloads]
    if len({os.path.abspath(p) for p in paths}) != len(paths):
        raise InputError(f"two outputs go to the same file ({', '.join(map(str, paths))}); give each its own path")
    staged: list[tuple[str, Path]] = []
    current = None
    try:
        for path, data in zip(paths, payloads.values()):
            current = path
            folder = path.parent if str(path.parent) else Path(".")
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".tmp")
            staged.append((tmp, path))
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            # mkstemp makes the file private (0600); give it the permissions a plain open() would
            os.chmod(tmp, path.stat().st_mode & 0o7777 if path.exists() else 0o644)
        while staged:
            tmp, path = staged[0]
            current = path
            os.replace(tmp, path)
            staged.pop(0)
    except OSError as exc:
        raise InputError(f"cannot write {current}: {exc.strerror or exc}") from None
    finally:
        for tmp, _ in staged:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
    return paths
