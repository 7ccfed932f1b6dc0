"""Atomic file output for every writer in the package (CLI, figures, DOT/SVG and JSON exports): a set
of files appears as one unit, all or none, even when the writer is killed (SIGKILL, a power cut) in
the middle of it (its paths are checked before any work: output_paths.py).

The commit protocol. A set gets a random 128-bit token. In every target folder the writer first creates
(O_EXCL) a journal `.mesocircuit-<host>-<pid>-<token>.set`, holds an flock on it while it works, and
records in it, before making each one, every file it makes there: the staged copy of each target and a
hard link that keeps each old target. Every journal of a set lists the whole set. When all copies are
complete and synced, one file `.mesocircuit-<host>-<pid>-<token>.commit` is created in the first folder:
that is the commit point. Then the copies are moved into place, and the extra files are removed (the
commit mark first, the journals last). A move that fails renames the mark to `.abort` and puts the old
files back.

Recovery (`remove_stale_temps`, sweeper.py, run on every folder before a set is written there): a
journal whose writer is gone (its flock free, its pid dead on this host) is finished as its mark says: no mark, the
set never happened (the staged files are removed); `.commit`, the remaining copies are moved into place
(the whole new set appears); `.abort`, the old files are put back. Only files a journal names (with the
token only that writer knew, and the inode it recorded) are ever removed, so a user's file that merely
looks like a temporary file is never touched."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import stat
import time
from collections.abc import Mapping
from pathlib import Path

from mesocircuit.core.errors import InputError
from mesocircuit.io.journal import clean_set, roll_forward, undo_moves
from mesocircuit.io.output_paths import check_inside, check_output_path, folder_of, output_label, refuse_special
from mesocircuit.io.sweeper import remove_stale_temps
from mesocircuit.io.temp_files import DIR_FLAGS, NOFOLLOW, TEMP_TAG, entry_name, fsync_fd, host_tag

__all__ = ["atomic_write", "atomic_write_all", "PAUSE_ENV"]

# tests only: "POINT:FILE" makes a writer create FILE and sleep at POINT ("created": a staged file made but
# not yet recorded, "prepared", "committed", "moved-K" after the K-th move, "cleaning"), so that a test can
# SIGKILL it at that exact moment
PAUSE_ENV = "MESOCIRCUIT_TEST_PAUSE"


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
            check_inside(path, roots[path], output_label(path, None))
    real_of = {path: os.path.realpath(folder_of(path)) for path in paths}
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
                    check_inside(path, roots[path], output_label(path, None))
                refuse_special(Path(real_of[path]) / path.name, output_label(path, None), writer.dirs[real_of[path]])
            current = None
            writer.commit()
    except OSError as exc:
        where = str(current) if current is not None else ", ".join(str(p) for p in paths)
        raise InputError(f"cannot write {where!r}: {exc.strerror or exc}") from None
    finally:
        writer.close()
    return paths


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
        self.stem = f".{TEMP_TAG}-{host_tag()}-{os.getpid()}-{secrets.token_hex(16)}"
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
            self.dirs[folder] = os.open(folder, DIR_FLAGS)
            fd = os.open(self.stem + ".set", os.O_RDWR | os.O_CREAT | os.O_EXCL | NOFOLLOW, 0o600,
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
        entry = {"i": i, "folder": folder, "target": name, "tmp": entry_name(name, self.stem, i, "tmp"),
                 "existed": existed}
        self.entries.append(entry)
        self._record(entry)   # named before it exists: recovery may remove only what a journal names
        fd = os.open(entry["tmp"], os.O_WRONLY | os.O_CREAT | os.O_EXCL | NOFOLLOW, 0o600, dir_fd=d)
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
            backup = entry_name(entry["target"], self.stem, entry["i"], "old")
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
        os.close(os.open(self.stem + ".commit", os.O_WRONLY | os.O_CREAT | os.O_EXCL | NOFOLLOW, 0o600,
                         dir_fd=d0))
        fsync_fd(d0)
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
            undo_moves(self.entries, self.dirs)
            raise
        finally:
            for d in self.dirs.values():
                fsync_fd(d)
        self.state = "done"

    def close(self) -> None:
        """Remove what the set made besides its outputs (nothing but the outputs outlives a write)."""
        if self.state == "committed":   # interrupted (not by an OSError) after the commit mark: finish the set
            roll_forward(self.entries, self.dirs)
        if self.state == "done":
            _pause("cleaning")
        clean_set(self.entries, self.dirs, self.stem, self.primary, self.folders)
        for fd in list(self.journals.values()) + list(self.dirs.values()):
            with contextlib.suppress(OSError):
                os.close(fd)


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
                fd = os.open(folder, DIR_FLAGS)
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
