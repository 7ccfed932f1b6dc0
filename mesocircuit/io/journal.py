"""A set's journal (the commit protocol: atomic.py): reading one back, and finishing the set it
describes, forward (committed: every copy moved into place), back (aborted: the old files put back)
and clean (every file of the set but its outputs removed). Only files a journal names, by the set's
token and the inode recorded, are ever removed or moved."""

from __future__ import annotations

import contextlib
import json
import os
import stat

from mesocircuit.io.temp_files import entry_name

__all__ = ["roll_forward", "undo_moves", "clean_set", "read_journal", "journal_entries"]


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


def roll_forward(entries: list[dict], dirs: dict) -> None:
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


def undo_moves(entries: list[dict], dirs: dict) -> None:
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


def clean_set(entries: list[dict], dirs: dict, stem: str, primary: str, folders: list) -> list[str]:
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


def read_journal(fd: int) -> list[dict]:
    """The journal's lines (JSON objects) from `fd`; a line cut short by a killed writer is skipped."""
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


def journal_entries(lines: list[dict], folders: list, stem: str) -> list[dict]:
    """The journal's entries, each checked to name only our own temporary files in its set's folders."""
    entries: dict[int, dict] = {}
    for line in lines:
        i = line.get("i")
        if not isinstance(i, int) or isinstance(i, bool):
            continue
        if "target" in line:
            target, folder = line.get("target"), line.get("folder")
            if (not isinstance(target, str) or folder not in folders or "/" in target or target in ("", ".", "..")
                    or line.get("tmp") != entry_name(target, stem, i, "tmp")):
                raise ValueError("not our journal")
            entries[i] = {"i": i, "folder": folder, "target": target, "tmp": line["tmp"],
                          "existed": bool(line.get("existed"))}
        elif i in entries:
            entry = entries[i]
            if "ino" in line and isinstance(line["ino"], int):
                entry["ino"] = line["ino"]
            if line.get("backup") == entry_name(entry["target"], stem, i, "old"):
                entry["backup"] = line["backup"]
            if "backup_ino" in line and isinstance(line["backup_ino"], int):
                entry["backup_ino"] = line["backup_ino"]
    return list(entries.values())
