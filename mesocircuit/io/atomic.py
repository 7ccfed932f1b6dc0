"""Atomic file output for every writer in the package (CLI, figures, DOT/SVG and JSON exports):
paths are checked before any work (only regular files are ever replaced, never a run's own input, and a
spec's outputs never leave the spec's real folder), and a set of files appears as one unit, all or
none, even when the writer is killed (SIGKILL, a power cut) in the middle of it.

The commit protocol. A set gets a random 128-bit token. In every target folder the writer first creates
(O_EXCL) a journal `.mesocircuit-<host>-<pid>-<token>.set`, holds an flock on it while it works, and
records in it, before making each one, every file it makes there: the staged copy of each target and a
hard link that keeps each old target. Every journal of a set lists the whole set. When all copies are
complete and synced, one file `.mesocircuit-<host>-<pid>-<token>.commit` is created in the first folder:
that is the commit point. Then the copies are moved into place, and the extra files are removed (the
commit mark first, the journals last). A move that fails renames the mark to `.abort` and puts the old
files back.

Recovery (`remove_stale_temps`, run on every folder before a set is written there): a journal whose
writer is gone (its flock free, its pid dead on this host) is finished as its mark says: no mark, the
set never happened (the staged files are removed); `.commit`, the remaining copies are moved into place
(the whole new set appears); `.abort`, the old files are put back. Only files a journal names (with the
token only that writer knew, and the inode it recorded) are ever removed, so a user's file that merely
looks like a temporary file is never touched."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import socket
import stat
import time
import zlib
from collections.abc import Mapping
from pathlib import Path

from mesocircuit.core.errors import InputError

__all__ = ["check_output_path", "check_inside", "refuse_inputs", "atomic_write", "atomic_write_all",
           "remove_stale_temps", "TEMP_TAG", "PAUSE_ENV"]

TEMP_TAG = "mesocircuit"
# tests only: "POINT:FILE" makes a writer create FILE and sleep at POINT ("created": a staged file made but
# not yet recorded, "prepared", "committed", "moved-K" after the K-th move, "cleaning"), so that a test can
# SIGKILL it at that exact moment
PAUSE_ENV = "MESOCIRCUIT_TEST_PAUSE"
_NAME_KEEP = 80  # characters of the target's name kept in a temporary name (file names stop at 255 bytes)
_JOURNAL_MAX = 4 * 2**20  # a journal lists a few files; anything larger is not ours
_SPECIAL = {stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device", stat.S_IFIFO: "a FIFO (named pipe)",
            stat.S_IFSOCK: "a socket"}
_DIR_FLAGS = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def _host_tag() -> str:
    # a pid means nothing on another machine sharing the folder (NFS): only our host's files are judged
    return f"{zlib.crc32(socket.gethostname().encode()) & 0xFFFFFFFF:08x}"


def _label(path, what: str | None) -> str:
    return f"{str(path)!r} ({what})" if what else repr(str(path))


def check_output_path(path, what: str | None = None, inside=None) -> Path:
    """Refuse, before any work, an output path that cannot be written: a name with a NUL byte, an
    existing folder, something that exists and is not a regular file (a symbolic link, a device such
    as /dev/null, a FIFO, a socket), a missing or unwritable parent folder, and, with `inside` (a
    folder), a path whose real location is outside that folder's real location. `what` names the
    option (e.g. "--json")."""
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
    if inside is not None:
        check_inside(path, inside, label)
    return path


def check_inside(path, root, label: str) -> None:
    """Refuse `path` unless its real location (every folder on the way resolved through its symbolic
    links) lies inside the real location of the folder `root`: a spec's outputs stay in its folder."""
    real_root = os.path.realpath(root)
    real = os.path.join(os.path.realpath(_folder(Path(path))), Path(path).name)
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
    siblings (the staged copy and the kept old file: _entry_name) would be, before anything else asks the
    system about it."""
    name, whole = len(os.fsencode(path.name)), len(os.fsencode(str(path)))
    folder = _folder(path)
    stem = f".{TEMP_TAG}-{_host_tag()}-{os.getpid()}-{'0' * 32}"   # a set's stem (Journal), at its length
    temp = len(os.fsencode(os.path.join(folder, _entry_name(path.name, stem, 999, "old"))))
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


def _refuse_special(path: Path, label: str, dir_fd: int | None = None) -> None:
    """Only a regular file may be replaced: os.replace over a symbolic link, a device or a FIFO would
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
                raise InputError(f"cannot write {_label(out, flag)}: it is the run's input {what} ({str(path)!r}); "
                                 f"writing it would destroy what the run reads; give the output another path")


def atomic_write(path, data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and os.replace, so the
    target is either the old file or the complete new one; the temporary file never outlives a failure."""
    return atomic_write_all({path: data})[0]


def atomic_write_all(payloads: Mapping, inside: Mapping | None = None) -> list[Path]:
    """Write several files as one unit, all or none, under the commit protocol of the module docstring
    (so even a writer killed half way leaves a set that the next write into one of its folders finishes
    or undoes), under an exclusive advisory lock (flock) on every target folder, so that two runs writing
    the same paths leave one run's whole set, never a mix. `inside` maps a path to the folder it must
    stay in (a spec's folder), checked by real location before any work and again just before the move.
    A failed move puts back the targets already moved. OSErrors become InputError naming the path."""
    paths = [check_output_path(p) for p in payloads]
    if not paths:
        return paths
    if len({os.path.abspath(p) for p in paths}) != len(paths):
        raise InputError(f"two outputs go to the same file ({', '.join(repr(str(p)) for p in paths)}); give each "
                         f"its own path")
    roots = {Path(p): root for p, root in (inside or {}).items()}
    for path in paths:
        if path in roots:
            check_inside(path, roots[path], _label(path, None))
    real_of = {path: os.path.realpath(_folder(path)) for path in paths}
    if len({(real_of[p], p.name) for p in paths}) != len(paths):   # two names of one folder (a link)
        shown = ", ".join(repr(str(p)) for p in paths)
        raise InputError(f"two outputs go to the same file through a symbolic link ({shown}); give each its own "
                         f"path")
    folders = sorted(set(real_of.values()))
    for folder in folders:
        remove_stale_temps(folder)
    writer = _SetWriter(folders)
    current = None
    try:
        writer.open()
        for path, data in zip(paths, payloads.values()):
            current = path
            writer.stage(real_of[path], path.name, data)
        with _locked(folders):
            for path in paths:  # something may have appeared at a path, or a folder moved, since the check
                current = path
                writer.verify(real_of[path])
                if path in roots:
                    check_inside(path, roots[path], _label(path, None))
                _refuse_special(Path(real_of[path]) / path.name, _label(path, None), writer.dirs[real_of[path]])
            current = None
            writer.commit()
    except OSError as exc:
        where = str(current) if current is not None else ", ".join(str(p) for p in paths)
        raise InputError(f"cannot write {where!r}: {exc.strerror or exc}") from None
    finally:
        writer.close()
    return paths


def _folder(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def _pause(point: str) -> None:
    """Tests only (PAUSE_ENV): stop here long enough to be killed."""
    wanted = os.environ.get(PAUSE_ENV)
    if not wanted:
        return
    at, _, flag = wanted.partition(":")
    if at == point and flag:
        Path(flag).write_text(str(os.getpid()))
        time.sleep(60)


class _SetWriter:
    """One set being written: its journals (one per folder, each listing the whole set), the staged copies,
    the backups of the old targets, and the commit mark."""

    def __init__(self, folders):
        self.folders = list(folders)
        self.primary = self.folders[0]
        self.stem = f".{TEMP_TAG}-{_host_tag()}-{os.getpid()}-{secrets.token_hex(16)}"
        self.dirs: dict[str, int] = {}
        self.journals: dict[str, int] = {}
        self.entries: list[dict] = []
        self.state = "new"

    def open(self) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            fcntl = None
        for folder in self.folders:
            self.dirs[folder] = os.open(folder, _DIR_FLAGS)
            fd = os.open(self.stem + ".set", os.O_RDWR | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o600,
                         dir_fd=self.dirs[folder])
            self.journals[folder] = fd
            if fcntl is not None:
                with contextlib.suppress(OSError):
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        self._record({"token": self.stem, "primary": self.primary, "folders": self.folders})

    def _record(self, line: dict) -> None:
        text = (json.dumps(line) + "\n").encode()
        for fd in self.journals.values():
            os.write(fd, text)

    def stage(self, folder: str, name: str, data: bytes) -> None:
        i = len(self.entries)
        d = self.dirs[folder]
        try:
            old = os.lstat(name, dir_fd=d)
            existed = stat.S_ISREG(old.st_mode)
        except FileNotFoundError:
            old, existed = None, False
        entry = {"i": i, "folder": folder, "target": name, "tmp": _entry_name(name, self.stem, i, "tmp"),
                 "existed": existed}
        self.entries.append(entry)
        self._record(entry)   # named before it exists: recovery may remove only what a journal names
        fd = os.open(entry["tmp"], os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o600, dir_fd=d)
        try:
            _pause("created")
            entry["ino"] = os.fstat(fd).st_ino
            self._record({"i": i, "ino": entry["ino"]})
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
            # the temporary file is private (0600); give it the permissions the old file had, or 0644
            os.fchmod(fd, old.st_mode & 0o7777 if existed else 0o644)
        finally:
            os.close(fd)

    def verify(self, folder: str) -> None:
        """The folder is still the one staged into (no symbolic link swapped in on the way since)."""
        here = os.path.realpath(folder)
        st, held = os.stat(folder), os.fstat(self.dirs[folder])
        if here != folder or (st.st_dev, st.st_ino) != (held.st_dev, held.st_ino):
            raise InputError(f"cannot write into {folder!r}: the folder was moved or replaced (a symbolic link?) "
                             f"while the outputs were being written; nothing was replaced, run again")

    def commit(self) -> None:
        for entry in self.entries:   # keep each old file (a hard link), so that a failed move can be undone
            if not entry["existed"]:
                continue
            backup = _entry_name(entry["target"], self.stem, entry["i"], "old")
            self._record({"i": entry["i"], "backup": backup})
            d = self.dirs[entry["folder"]]
            try:
                os.link(entry["target"], backup, src_dir_fd=d, dst_dir_fd=d, follow_symlinks=False)
            except OSError:
                continue  # no hard links here (some network and FUSE file systems): no undo for this one
            entry["backup"] = backup
            entry["backup_ino"] = os.lstat(backup, dir_fd=d).st_ino
            self._record({"i": entry["i"], "backup_ino": entry["backup_ino"]})
        for fd in self.journals.values():
            os.fsync(fd)
        _pause("prepared")
        d0 = self.dirs[self.primary]
        os.close(os.open(self.stem + ".commit", os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o600,
                         dir_fd=d0))
        _fsync_fd(d0)
        self.state = "committed"
        _pause("committed")
        try:
            for k, entry in enumerate(self.entries, start=1):
                d = self.dirs[entry["folder"]]
                os.replace(entry["tmp"], entry["target"], src_dir_fd=d, dst_dir_fd=d)
                _pause(f"moved-{k}")
        except OSError:
            os.rename(self.stem + ".commit", self.stem + ".abort", src_dir_fd=d0, dst_dir_fd=d0)
            self.state = "aborted"
            _undo(self.entries, self.dirs)
            raise
        finally:
            for d in self.dirs.values():
                _fsync_fd(d)
        self.state = "done"

    def close(self) -> None:
        """Remove what the set made besides its outputs (nothing but the outputs outlives a write)."""
        if self.state == "committed":   # interrupted (not by an OSError) after the commit mark: finish the set
            _roll_forward(self.entries, self.dirs)
        if self.state == "done":
            _pause("cleaning")
        _clean(self.entries, self.dirs, self.stem, self.primary, self.folders)
        for fd in list(self.journals.values()) + list(self.dirs.values()):
            with contextlib.suppress(OSError):
                os.close(fd)


def _entry_name(target: str, stem: str, i: int, what: str) -> str:
    return f".{target[:_NAME_KEEP]}{stem}-{i}.{what}.tmp"


def _same_file(name: str, d: int, ino) -> bool:
    try:
        st = os.lstat(name, dir_fd=d)
    except OSError:
        return False
    return stat.S_ISREG(st.st_mode) and ino is not None and st.st_ino == ino


def _unlink_if(name: str, d: int, ino) -> bool:
    """Remove our file `name`: the inode the journal recorded, or, where the writer was killed before it
    could record one, a regular file of ours by that name (it carries the set's token, which the journal
    named before the file was made)."""
    if _same_file(name, d, ino) or (ino is None and _ours_by_name(name, d)):
        with contextlib.suppress(OSError):
            os.unlink(name, dir_fd=d)
            return True
    return False


def _ours_by_name(name: str, d: int) -> bool:
    try:
        st = os.lstat(name, dir_fd=d)
    except OSError:
        return False
    return stat.S_ISREG(st.st_mode) and (not hasattr(os, "geteuid") or st.st_uid == os.geteuid())


def _roll_forward(entries: list[dict], dirs: dict) -> None:
    """Committed: move every copy not yet moved into place (the whole new set appears)."""
    for entry in entries:
        d = dirs[entry["folder"]]
        if _same_file(entry["tmp"], d, entry.get("ino")):
            try:
                mode = os.lstat(entry["target"], dir_fd=d).st_mode
            except FileNotFoundError:
                mode = stat.S_IFREG
            if stat.S_ISREG(mode):   # never over a link or a device that appeared meanwhile
                with contextlib.suppress(OSError):
                    os.replace(entry["tmp"], entry["target"], src_dir_fd=d, dst_dir_fd=d)


def _undo(entries: list[dict], dirs: dict) -> None:
    """Aborted after some moves: put every old file back, remove every new file that had no old one."""
    for entry in entries:
        d = dirs[entry["folder"]]
        if _same_file(entry["tmp"], d, entry.get("ino")):
            continue   # never moved: the old file is in place
        if not _same_file(entry["target"], d, entry.get("ino")):
            continue   # not ours (any more): leave it
        if entry.get("backup") and _same_file(entry["backup"], d, entry.get("backup_ino")):
            with contextlib.suppress(OSError):
                os.replace(entry["backup"], entry["target"], src_dir_fd=d, dst_dir_fd=d)
        elif not entry["existed"]:
            with contextlib.suppress(OSError):
                os.unlink(entry["target"], dir_fd=d)


def _clean(entries: list[dict], dirs: dict, stem: str, primary: str, folders: list) -> list[str]:
    """Remove the staged copies and backups still there, then the mark, then the journals (the primary's
    last), so that a kill at any point here leaves a state recovery reads right. Returns the names removed."""
    removed = []
    for entry in entries:
        d = dirs.get(entry["folder"])
        if d is None:
            continue
        if _unlink_if(entry["tmp"], d, entry.get("ino")):
            removed.append(entry["tmp"])
        if entry.get("backup") and _unlink_if(entry["backup"], d, entry.get("backup_ino")):
            removed.append(entry["backup"])
    d0 = dirs.get(primary)
    for mark in (".commit", ".abort"):
        if d0 is not None:
            with contextlib.suppress(OSError):
                os.unlink(stem + mark, dir_fd=d0)
    for folder in sorted(folders, key=lambda f: f == primary):
        d = dirs.get(folder)
        if d is not None:
            with contextlib.suppress(OSError):
                os.unlink(stem + ".set", dir_fd=d)
                removed.append(stem + ".set")
    return removed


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
                fd = os.open(folder, _DIR_FLAGS)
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


def _fsync_fd(fd: int) -> None:
    with contextlib.suppress(OSError):
        os.fsync(fd)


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
    """Finish the sets that writers of this package left unfinished in `folder` when they were killed
    (kill -9, a power cut): each journal made on this host, owned by this user, whose writer is gone
    (pid not running, journal not locked) is completed or undone as its commit mark says (module
    docstring), and the files it names are removed. A file is removed only when a journal names it
    (token and inode), so a user's file is never touched whatever its name. Returns the names removed."""
    removed = []
    host = _host_tag()
    try:
        names = [e.name for e in os.scandir(folder)]
    except OSError:
        return removed
    prefix = f".{TEMP_TAG}-{host}-"
    for name in names:
        if not (name.startswith(prefix) and name.endswith(".set")):
            continue
        stem = name[:-len(".set")]
        parts = stem[len(prefix):].split("-")
        if len(parts) != 2 or not parts[0].isdigit() or len(parts[1]) != 32:
            continue
        pid = int(parts[0])
        if pid == os.getpid():
            continue
        with contextlib.suppress(OSError, ValueError):
            removed += _recover(os.path.realpath(folder), stem)
    return removed


def _recover(folder: str, stem: str) -> list[str]:
    """Finish one dead writer's set, found through its journal in `folder` (see remove_stale_temps).
    Only folders that hold a journal of the set are touched: a journal cannot make us act in a folder
    it was not written in."""
    held = []
    dirs: dict[str, int] = {}
    try:
        here = _open_journal(folder, stem)
        if here is None:
            return []
        held.append(here)
        lines = _read_journal(here)
        header = lines[0] if lines else {}
        folders, primary = header.get("folders"), header.get("primary")
        if (header.get("token") != stem or not isinstance(folders, list) or folder not in folders
                or primary not in folders or not all(isinstance(f, str) and os.path.isabs(f) for f in folders)):
            return []
        live = [folder]
        for other in sorted(set(folders) - {folder}):
            if os.path.realpath(other) != other:
                continue   # now reached through a link: not the folder the set was written in
            fd = _open_journal(other, stem)
            if fd is None:
                if other == primary:   # the primary journal goes last: the set is finished, only ours is left
                    live = []
                    break
                continue   # finished there (or never begun)
            held.append(fd)
            live.append(other)
        dirs[folder] = os.open(folder, _DIR_FLAGS)
        if not live:
            return _clean([], dirs, stem, primary, [folder])
        for other in live:
            dirs.setdefault(other, os.open(other, _DIR_FLAGS))
        entries = [e for e in _entries(lines[1:], folders, stem) if e["folder"] in dirs]
        marks = [m for m in (".commit", ".abort") if primary in dirs and _exists(stem + m, dirs[primary])]
        if marks == [".commit"]:
            _roll_forward(entries, dirs)
        elif marks:
            _undo(entries, dirs)
        for d in dirs.values():
            _fsync_fd(d)
        return _clean(entries, dirs, stem, primary, live)
    except (OSError, ValueError, KeyError, TypeError):
        return []
    finally:
        for fd in held + list(dirs.values()):
            with contextlib.suppress(OSError):
                os.close(fd)


def _open_journal(folder: str, stem: str):
    """The journal `stem`.set in `folder`, opened and locked, when it is ours and its writer is gone;
    None otherwise (missing, a link, someone else's, or still locked by a live writer or a recovery).
    The writer holds an flock on it while it lives, so a reused pid cannot keep a dead set unfinished;
    where the file system has no flock, the writer's pid (in the name) decides."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return None
    try:
        fd = os.open(os.path.join(folder, stem + ".set"), os.O_RDONLY | _NOFOLLOW)
    except OSError:
        return None
    st = os.fstat(fd)
    uid = os.geteuid() if hasattr(os, "geteuid") else st.st_uid
    try:
        if not stat.S_ISREG(st.st_mode) or st.st_uid != uid or st.st_size > _JOURNAL_MAX:
            raise BlockingIOError
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise
        except OSError:   # no flock here: judge by the writer's pid
            if _pid_alive(int(stem.rsplit("-", 2)[-2])):
                raise BlockingIOError from None
    except (BlockingIOError, ValueError):
        os.close(fd)
        return None
    return fd


def _read_journal(fd: int) -> list[dict]:
    chunks = []
    while chunk := os.read(fd, 1 << 16):
        chunks.append(chunk)
    out = []
    for line in b"".join(chunks).split(b"\n"):
        try:
            item = json.loads(line)
        except ValueError:
            continue   # the last line of a killed writer may be cut short
        if isinstance(item, dict):
            out.append(item)
    return out


def _entries(lines: list[dict], folders: list, stem: str) -> list[dict]:
    """The journal's entries, each checked to name only our own temporary files in its set's folders."""
    entries: dict[int, dict] = {}
    for line in lines:
        i = line.get("i")
        if not isinstance(i, int) or isinstance(i, bool):
            continue
        if "target" in line:
            target, folder = line.get("target"), line.get("folder")
            if (not isinstance(target, str) or folder not in folders or "/" in target or target in ("", ".", "..")
                    or line.get("tmp") != _entry_name(target, stem, i, "tmp")):
                raise ValueError("not our journal")
            entries[i] = {"i": i, "folder": folder, "target": target, "tmp": line["tmp"],
                          "existed": bool(line.get("existed"))}
        elif i in entries:
            entry = entries[i]
            if "ino" in line and isinstance(line["ino"], int):
                entry["ino"] = line["ino"]
            if line.get("backup") == _entry_name(entry["target"], stem, i, "old"):
                entry["backup"] = line["backup"]
            if "backup_ino" in line and isinstance(line["backup_ino"], int):
                entry["backup_ino"] = line["backup_ino"]
    return list(entries.values())


def _exists(name: str, d: int) -> bool:
    try:
        os.lstat(name, dir_fd=d)
    except OSError:
        return False
    return True
