"""The sweeper: before a set is written into a folder, the sets that killed writers of this package
left unfinished there are finished or undone as their commit marks say (the protocol: atomic.py),
judged only by journals made on this host, owned by this user, whose writer is gone."""

from __future__ import annotations

import contextlib
import os
import stat

from mesocircuit.io.journal import clean_set, journal_entries, read_journal, roll_forward, undo_moves
from mesocircuit.io.temp_files import DIR_FLAGS, NOFOLLOW, TEMP_TAG, fsync_fd, host_tag

__all__ = ["remove_stale_temps"]

_JOURNAL_MAX = 4 * 2**20  # a journal lists a few files; anything larger is not ours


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
    host = host_tag()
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
        lines = read_journal(here)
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
        dirs[folder] = os.open(folder, DIR_FLAGS)
        if not live:
            return clean_set([], dirs, stem, primary, [folder])
        for other in live:
            dirs.setdefault(other, os.open(other, DIR_FLAGS))
        entries = [e for e in journal_entries(lines[1:], folders, stem) if e["folder"] in dirs]
        marks = [m for m in (".commit", ".abort") if primary in dirs and _exists(stem + m, dirs[primary])]
        if marks == [".commit"]:
            roll_forward(entries, dirs)
        elif marks:
            undo_moves(entries, dirs)
        for d in dirs.values():
            fsync_fd(d)
        return clean_set(entries, dirs, stem, primary, live)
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
        fd = os.open(os.path.join(folder, stem + ".set"), os.O_RDONLY | NOFOLLOW)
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


def _exists(name: str, d: int) -> bool:
    try:
        os.lstat(name, dir_fd=d)
    except OSError:
        return False
    return True
