"""Output paths checked before any work: only regular files are ever replaced, never a run's own
input, names and paths the system takes (with their temporary siblings), and a spec's outputs never
leave the spec's real folder (confinement)."""

from __future__ import annotations

import contextlib
import os
import stat
from collections.abc import Mapping
from pathlib import Path

from mesocircuit.core.errors import InputError
from mesocircuit.io.temp_files import TEMP_TAG, entry_name, host_tag

__all__ = ["check_output_path", "check_inside", "refuse_inputs", "refuse_special", "output_label", "folder_of"]

_SPECIAL = {stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device", stat.S_IFIFO: "a FIFO (named pipe)",
            stat.S_IFSOCK: "a socket"}


def output_label(path, what: str | None) -> str:
    """A path for a message, with the option that named it (`what`, e.g. "--json")."""
    return f"{str(path)!r} ({what})" if what else repr(str(path))


def check_output_path(path, what: str | None = None, inside=None) -> Path:
    """Refuse, before any work, an output path that cannot be written: a name with a NUL byte, an
    existing folder, something that exists and is not a regular file (a symbolic link, a device such
    as /dev/null, a FIFO, a socket), a missing or unwritable parent folder, and, with `inside` (a
    folder), a path whose real location is outside that folder's real location. `what` names the
    option (e.g. "--json")."""
    label = output_label(path, what)
    if "\x00" in str(path):
        raise InputError(f"cannot write {label}: the path contains a NUL byte; give a plain file name")
    path = Path(path)
    _refuse_long(path, label)
    if not path.name or path.is_dir():
        raise InputError(f"cannot write {label}: it is a folder; give a file name inside it")
    refuse_special(path, label)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {label}: the folder {str(folder)!r} does not exist; create it first")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"cannot write {label}: the folder {str(folder)!r} is not writable")
    if inside is not None:
        check_inside(path, inside, label)
    return path


def check_inside(path, root, label: str) -> None:
    """Refuse `path` unless its real location (every folder on the way resolved through its symbolic
    links) lies inside the real location of the folder `root`: a spec's outputs stay in its folder."""
    real_root = os.path.realpath(root)
    real = os.path.join(os.path.realpath(folder_of(Path(path))), Path(path).name)
    if os.path.commonpath([real_root, real]) != real_root:
        raise InputError(f"cannot write {label}: it leads to {real!r} (through a symbolic link), outside the "
                         f"spec's folder {real_root!r}; a spec may only write inside its folder, so give the path "
                         f"on the command line instead")


def _limit(folder: Path, name: str, default: int) -> int:
    try:
        return int(os.pathconf(folder if folder.is_dir() else ".", name))
    except (OSError, ValueError):
        return default


def _refuse_long(path: Path, label: str) -> None:
    """Refuse a file name or path longer than the system takes (ENAMETOOLONG), and one whose temporary
    siblings (the staged copy and the kept old file: entry_name) would be, before anything else asks the
    system about it."""
    name, whole = len(os.fsencode(path.name)), len(os.fsencode(str(path)))
    folder = folder_of(path)
    stem = f".{TEMP_TAG}-{host_tag()}-{os.getpid()}-{'0' * 32}"   # a set's stem (Journal), at its length
    temp = len(os.fsencode(os.path.join(folder, entry_name(path.name, stem, 999, "old"))))
    limit_name = _limit(folder, "PC_NAME_MAX", 255)
    limit_path = _limit(Path("."), "PC_PATH_MAX", 4096)
    if name > limit_name:
        raise InputError(f"cannot write {_short_label(path, label)}: its file name is {name} bytes, more than the "
                         f"{limit_name} this file system allows; give a shorter name")
    if max(whole, temp) >= limit_path:
        raise InputError(f"cannot write {_short_label(path, label)}: the path is {whole} bytes (with its temporary "
                         f"file up to {max(whole, temp)}), more than the {limit_path - 1} the system takes; give a "
                         f"shorter path (fewer or shorter folder names)")


def _short_label(path: Path, label: str) -> str:
    return label if len(label) <= 120 else f"{label[:60]}...{label[-50:]}"


def refuse_special(path: Path, label: str, dir_fd: int | None = None) -> None:
    """Refuse `path` unless it is missing or a regular file (or a folder, which the caller reports): only
    a regular file may be replaced: os.replace over a symbolic link, a device or a FIFO would
    put a plain file where the system (or another program) expects that thing."""
    try:
        mode = os.lstat(path if dir_fd is None else path.name, dir_fd=dir_fd).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return  # a missing parent folder is reported by the folder check
    except OSError as exc:
        raise InputError(f"cannot write {label}: {exc.strerror or exc}") from None
    if stat.S_ISLNK(mode):
        raise InputError(f"cannot write {label}: it is a symbolic link (to {os.readlink(path)!r}); outputs "
                         f"replace only regular files, so name the real file or another path")
    if not stat.S_ISREG(mode) and not stat.S_ISDIR(mode):
        what = _SPECIAL.get(stat.S_IFMT(mode), "not a regular file")
        raise InputError(f"cannot write {label}: it exists and is {what}, not a regular file; outputs replace "
                         f"only regular files, so give another path")


def refuse_inputs(outputs: Mapping[str, object], inputs: Mapping[str, object]) -> None:
    """Refuse an output (label -> path) that is one of the run's inputs (label -> path: the spec, a
    plant or edge file, a graph JSON), by resolved path or, for existing files, by identity (a hard
    link), before any work: writing it would destroy what the run was asked to read."""
    known = []
    for what, path in inputs.items():
        if path is None or "\x00" in str(path):
            continue
        with contextlib.suppress(OSError):
            st = os.stat(path)
            known.append((what, path, os.path.realpath(path), (st.st_dev, st.st_ino)))
            continue
        known.append((what, path, os.path.realpath(path), None))
    for flag, out in outputs.items():
        if "\x00" in str(out):
            continue
        real = os.path.realpath(out)
        try:
            st = os.stat(out)
            ident = (st.st_dev, st.st_ino)
        except OSError:
            ident = None
        for what, path, in_real, in_ident in known:
            if real == in_real or (ident is not None and ident == in_ident):
                raise InputError(f"cannot write {output_label(out, flag)}: it is the run's input {what} ({str(path)!r}); "
                                 f"writing it would destroy what the run reads; give the output another path")


def folder_of(path: Path) -> Path:
    """The folder `path` is in ("." for a bare name)."""
    return path.parent if str(path.parent) else Path(".")
