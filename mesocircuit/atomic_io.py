"""Atomic file output for every writer in the package (CLI, figures, DOT/SVG and JSON exports):
paths are checked before any work (only regular files are ever replaced, never a run's own input),
a set of files is replaced as one unit (all or none, under an advisory lock on each target folder, so
two runs writing the same paths never mix their sets), and the temporary files carry the writer's
pid, so one left behind by a killed run is removed by the next run that writes into that folder."""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import socket
import stat
import zlib
from collections.abc import Mapping
from pathlib import Path

from mesocircuit.errors import InputError

__all__ = ["check_output_path", "refuse_inputs", "atomic_write", "atomic_write_all", "remove_stale_temps",
           "TEMP_TAG"]

# every temporary file is named .<target name>.mesocircuit-<host>-<pid>-<random>.tmp
TEMP_TAG = "mesocircuit"
_NAME_KEEP = 80  # characters of the target's name kept in a temporary name (file names stop at 255 bytes)
_TEMP = re.compile(rf"^\..*\.{TEMP_TAG}-([0-9a-f]{{8}})-([0-9]+)-[0-9a-f]+\.tmp$", re.DOTALL)
_SPECIAL = {stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device", stat.S_IFIFO: "a FIFO (named pipe)",
            stat.S_IFSOCK: "a socket"}


def _host_tag() -> str:
    # a pid means nothing on another machine sharing the folder (NFS): only our host's files are judged
    return f"{zlib.crc32(socket.gethostname().encode()) & 0xFFFFFFFF:08x}"


def _label(path, what: str | None) -> str:
    return f"{str(path)!r} ({what})" if what else repr(str(path))


def check_output_path(path, what: str | None = None) -> Path:
    """Refuse, before any work, an output path that cannot be written: a name with a NUL byte, an
    existing folder, something that exists and is not a regular file (a symbolic link, a device such
    as /dev/null, a FIFO, a socket), a missing or unwritable parent folder. `what` names the option
    (e.g. "--json")."""
    label = _label(path, what)
    if "\x00" in str(path):
        raise InputError(f"cannot write {label}: the path contains a NUL byte; give a plain file name")
    path = Path(path)
    _refuse_long(path, label)
    if not path.name or path.is_dir():
        raise InputError(f"cannot write {label}: it is a folder; give a file name inside it")
    _refuse_special(path, label)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {label}: the folder {str(folder)!r} does not exist; create it first")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"cannot write {label}: the folder {str(folder)!r} is not writable")
    return path


def _limit(folder: Path, name: str, default: int) -> int:
    try:
        return int(os.pathconf(folder if folder.is_dir() else ".", name))
    except (OSError, ValueError):
        return default


def _refuse_long(path: Path, label: str) -> None:
    """Refuse a file name or path longer than the system takes (ENAMETOOLONG), and one whose temporary
    sibling (_temp_path) would be, before anything else asks the system about it."""
    name, whole = len(os.fsencode(path.name)), len(os.fsencode(str(path)))
    folder = _folder(path)
    temp = len(os.fsencode(_temp_path(path)))  # the temporary sibling in the same folder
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


def _refuse_special(path: Path, label: str) -> None:
    """Only a regular file may be replaced: os.replace over a symbolic link, a device or a FIFO would
    put a plain file where the system (or another program) expects that thing."""
    try:
        mode = os.lstat(path).st_mode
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
                raise InputError(f"cannot write {_label(out, flag)}: it is the run's input {what} ({str(path)!r}); "
                                 f"writing it would destroy what the run reads; give the output another path")


def atomic_write(path, data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and os.replace, so the
    target is either the old file or the complete new one; the temporary file never outlives a failure."""
    return atomic_write_all({path: data})[0]


def atomic_write_all(payloads: Mapping) -> list[Path]:
    """Write several files as one unit: every payload goes to a temporary file in its target's folder
    first; only when all of them are complete are they moved into place (os.replace), under an
    exclusive advisory lock (flock) on every target folder, so that two runs writing the same paths
    leave one run's whole set, never a mix. If a move fails, the targets already moved are put back
    (the old files were kept as hard links), so a failure leaves no target changed and no temporary
    file behind. Stale temporary files of killed writers in those folders are removed first.
    OSErrors become InputError naming the path."""
    paths = [check_output_path(p) for p in payloads]
    if len({os.path.abspath(p) for p in paths}) != len(paths):
        raise InputError(f"two outputs go to the same file ({', '.join(repr(str(p)) for p in paths)}); give each "
                         f"its own path")
    folders = sorted({os.path.realpath(_folder(p)) for p in paths})
    for folder in folders:
        remove_stale_temps(folder)
    staged: list[tuple[str, Path]] = []
    current = None
    try:
        for path, data in zip(paths, payloads.values()):
            current = path
            tmp = _create_temp(path)
            staged.append((tmp, path))
            with open(tmp, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            # the temporary file is private (0600); give it the permissions the old file had, or 0644
            os.chmod(tmp, path.stat().st_mode & 0o7777 if path.is_file() else 0o644)
        with _locked(folders):
            for path in paths:  # something may have appeared at a path since the check
                current = path
                _refuse_special(path, _label(path, None))
            _replace_all(staged)
            staged.clear()
            for folder in folders:
                _fsync_folder(folder)
    except OSError as exc:
        raise InputError(f"cannot write {str(current)!r}: {exc.strerror or exc}") from None
    finally:
        for tmp, _ in staged:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
    return paths


def _folder(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def _temp_path(path: Path) -> str:
    name = f".{path.name[:_NAME_KEEP]}.{TEMP_TAG}-{_host_tag()}-{os.getpid()}-{secrets.token_hex(4)}.tmp"
    return os.path.join(_folder(path), name)


def _create_temp(path: Path) -> str:
    while True:
        tmp = _temp_path(path)
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600))
            return tmp
        except FileExistsError:
            continue


def _replace_all(staged: list[tuple[str, Path]]) -> None:
    """Move every staged file into place, or none: each existing target is first kept as a hard link
    (a temporary name), so that a failed move puts back the ones already made."""
    backups: dict[Path, str | None] = {}
    done: list[Path] = []
    try:
        for _, path in staged:
            backups[path] = None
            if path.is_file():
                keep = _temp_path(path)
                try:
                    os.link(path, keep)
                    backups[path] = keep
                except OSError:
                    pass  # no hard links here (some network and FUSE file systems): no undo for this one
        for tmp, path in staged:
            os.replace(tmp, path)
            done.append(path)
    except OSError:
        for path in reversed(done):
            with contextlib.suppress(OSError):
                if backups.get(path):
                    os.replace(backups.pop(path), path)
                else:
                    os.unlink(path)
        raise
    finally:
        for keep in backups.values():
            if keep:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(keep)


@contextlib.contextmanager
def _locked(folders):
    """An exclusive flock on each folder (opened read-only; in sorted order, so two writers never
    deadlock), held while the set is replaced. Where folders cannot be locked (no fcntl, or a file
    system without flock), the set is still replaced, unlocked."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    fds = []
    try:
        for folder in folders:
            try:
                fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
            except OSError:
                continue
            fds.append(fd)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
            except OSError:
                pass
        yield
    finally:
        for fd in fds:
            os.close(fd)  # closing the descriptor releases its lock


def _fsync_folder(folder: str) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    except (OverflowError, ValueError):
        return False
    return True


def remove_stale_temps(folder) -> list[str]:
    """Remove the temporary files that writers of this package left in `folder` when they were killed
    (kill -9, a power cut between staging and the move): our naming only, made on this host, owned by
    this user, whose writer pid is no longer running. Returns the names removed."""
    removed = []
    host, uid = _host_tag(), os.geteuid() if hasattr(os, "geteuid") else None
    try:
        entries = os.scandir(folder)
    except OSError:
        return removed
    with entries:
        for entry in entries:
            name = entry.name
            if not (name.startswith(".") and name.endswith(".tmp")):
                continue
            m = _TEMP.match(name)
            if m is None or m.group(1) != host:
                continue
            pid = int(m.group(2))
            if pid == os.getpid() or _pid_alive(pid):
                continue
            try:
                st = entry.stat(follow_symlinks=False)
                if not stat.S_ISREG(st.st_mode) or (uid is not None and st.st_uid != uid):
                    continue
                os.unlink(entry.path)
                removed.append(name)
            except OSError:
                continue
    return removed
