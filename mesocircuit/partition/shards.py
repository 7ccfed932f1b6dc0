"""The sharded graph folder: per part `part-NNNNN.blocks.parquet` and `part-NNNNN.edges.parquet`
(pyarrow; the columns of partition/tables.py), and `manifest.json` (schema `mesocircuit.shards/1`:
the plant sizes and provenance, the partition as node runs, the boundary links, and a sha256 per
file). The folder is written into a fresh temporary folder beside it and renamed once, so a reader
sees the whole set or nothing. `check_graph_dir` re-validates it part by part."""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
from pathlib import Path

import numpy as np

from mesocircuit.core.errors import InputError
from mesocircuit.partition.tables import BLOCK_COLUMNS, EDGE_COLUMNS, EXTERNAL, PLANT

__all__ = ["SCHEMA", "write_part", "temp_folder", "commit_folder", "read_part", "read_blocks", "check_graph_dir", "boundary_rows",
           "match_boundary", "load_manifest", "manifest_of"]

SCHEMA = "mesocircuit.shards/1"
MANIFEST = "manifest.json"


def _names(p: int) -> tuple[str, str]:
    return f"part-{p:05d}.blocks.parquet", f"part-{p:05d}.edges.parquet"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def write_part(folder: str, p: int, blocks: dict, edges: dict) -> dict:
    """Write part p's two tables into `folder` (a temporary folder); return {file: sha256}."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = {}
    for name, table, columns in zip(_names(p), (blocks, edges), (BLOCK_COLUMNS, EDGE_COLUMNS)):
        path = Path(folder) / name
        pq.write_table(pa.table({c: np.asarray(table[c]) for c in columns}), path)
        out[name] = _sha256(path)
    return out


def read_part(folder, p: int) -> tuple[dict, dict]:
    import pyarrow.parquet as pq

    tables = []
    for name in _names(p):
        t = pq.read_table(Path(folder) / name)
        tables.append({c: t.column(c).to_numpy() for c in t.column_names})
    return tables[0], tables[1]


def read_blocks(folder, p: int) -> dict:
    """Part p's blocks table only (what a reader needs of a part at the far end of a boundary link)."""
    import pyarrow.parquet as pq

    t = pq.read_table(Path(folder) / _names(p)[0])
    return {c: t.column(c).to_numpy() for c in t.column_names}


def boundary_rows(p: int, edges: dict) -> dict:
    """The boundary links part p's edge table names: incoming (key, dst local) and exports (key, src local)."""
    inc = edges["src"] == EXTERNAL
    exp = edges["dst"] == EXTERNAL
    return {"in_key": edges["key"][inc], "in_dst": edges["dst"][inc], "out_key": edges["key"][exp],
            "out_src": edges["src"][exp], "out_through": edges["through"][exp]}


def match_boundary(rows: list[dict]) -> dict:
    """The boundary links as columns (src_part, src, dst_part, dst, key, through): every incoming link
    matched with exactly one export of another part. InputError naming the first unmatched one."""
    ip = np.concatenate([np.full(r["in_key"].size, p) for p, r in enumerate(rows)]) if rows else np.zeros(0)
    ik = np.concatenate([r["in_key"] for r in rows]) if rows else np.zeros(0, np.int64)
    idst = np.concatenate([r["in_dst"] for r in rows]) if rows else np.zeros(0, np.int64)
    op = np.concatenate([np.full(r["out_key"].size, p) for p, r in enumerate(rows)]) if rows else np.zeros(0)
    ok = np.concatenate([r["out_key"] for r in rows]) if rows else np.zeros(0, np.int64)
    osrc = np.concatenate([r["out_src"] for r in rows]) if rows else np.zeros(0, np.int64)
    othr = np.concatenate([r["out_through"] for r in rows]) if rows else np.zeros(0, bool)
    if np.unique(ik).size != ik.size or np.unique(ok).size != ok.size:
        raise InputError("two boundary links share a key; the shards are inconsistent")
    oi, ii = np.argsort(ok), np.argsort(ik)
    if ok.size != ik.size or not np.array_equal(ok[oi], ik[ii]):
        missing = np.setxor1d(ok, ik)
        raise InputError(f"{missing.size} boundary link(s) are not matched on both sides "
                         f"(first key {int(missing[0]) if missing.size else '?'})")
    return {"key": ik[ii].astype(np.int64), "src_part": op[oi].astype(np.int64), "src": osrc[oi].astype(np.int64),
            "dst_part": ip[ii].astype(np.int64), "dst": idst[ii].astype(np.int64), "through": othr[oi].astype(bool)}


def temp_folder(target: Path) -> Path:
    """A fresh folder beside `target` for the shards (InputError when `target` is a file or a
    non-empty folder that is not a graph folder)."""
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise InputError(f"--graph-dir {target} is a file; name a folder (it is created)")
    if target.is_dir() and any(target.iterdir()) and not (target / MANIFEST).is_file():
        raise InputError(f"--graph-dir {target} exists and is not a sharded graph folder; name a new folder")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.parent / f".{target.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}"
    tmp.mkdir()
    return tmp


def commit_folder(tmp: Path, target: Path, manifest: dict) -> None:
    """Write the manifest into `tmp` and rename `tmp` to `target` (an old graph folder is moved aside
    first and removed after: the new one appears whole with one rename)."""
    tmp, target = Path(tmp), Path(target)
    data = json.dumps(manifest, indent=1, sort_keys=True).encode()
    with open(tmp / MANIFEST, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    old = None
    if target.exists():
        old = target.parent / f".{target.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
        os.rename(target, old)
    os.rename(tmp, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def manifest_of(plant_info: dict, provenance: dict, partition, boundary: dict, files: dict, counts: list) -> dict:
    return {"schema": SCHEMA, "plant": plant_info, "provenance": provenance,
            "partition": {"parts": partition.n_parts, "order": partition.order.tolist(),
                          "starts": partition.starts.tolist()},
            "parts": [{"blocks": c[0], "edges": c[1], "files": files[p]} for p, c in enumerate(counts)],
            "boundary": {k: np.asarray(v).tolist() for k, v in boundary.items()}}


def load_manifest(folder) -> dict:
    path = Path(folder) / MANIFEST
    if not path.is_file():
        raise InputError(f"{folder} has no {MANIFEST}: not a sharded graph folder (write one with --graph-dir)")
    try:
        man = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path} is not valid JSON ({exc})") from None
    if not isinstance(man, dict) or man.get("schema") != SCHEMA:
        raise InputError(f"{path}: schema is {man.get('schema') if isinstance(man, dict) else None!r}, expected {SCHEMA!r}")
    return man


def check_graph_dir(folder) -> dict:
    """Re-validate a sharded graph folder part by part: each file's sha256, the tables' columns, every
    local block id in range, every boundary link matched on both sides (the export in its source's
    part, the incoming edge in its destination's part, the same key and ends as the manifest). Returns
    a summary {parts, blocks, edges, boundary}; InputError naming the first problem."""
    folder = Path(folder)
    man = load_manifest(folder)
    try:
        parts = man["parts"]
        bnd = {k: np.asarray(v, dtype=np.int64 if k != "through" else bool) for k, v in man["boundary"].items()}
        n_parts = int(man["partition"]["parts"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{folder / MANIFEST}: missing or malformed entry ({exc})") from None
    if len(parts) != n_parts:
        raise InputError(f"{folder / MANIFEST}: {len(parts)} part entries for {n_parts} parts")
    rows, blocks_total, edges_total = [], 0, 0
    for p, entry in enumerate(parts):
        for name in _names(p):
            path = folder / name
            if not path.is_file():
                raise InputError(f"part {p}: {name} is missing")
            want = entry["files"].get(name)
            if _sha256(path) != want:
                raise InputError(f"part {p}: {name} does not match its sha256 in the manifest (changed or damaged)")
        blocks, edges = read_part(folder, p)
        for cols, table, what in ((BLOCK_COLUMNS, blocks, "blocks"), (EDGE_COLUMNS, edges, "edges")):
            missing = [c for c in cols if c not in table]
            if missing:
                raise InputError(f"part {p}: the {what} table lacks {', '.join(missing)}")
        nb = blocks["kind"].size
        if nb != entry["blocks"]:
            raise InputError(f"part {p}: {nb} blocks, the manifest says {entry['blocks']}")
        for end in ("src", "dst"):
            ids = edges[end]
            bad = (ids >= nb) | ((ids < 0) & (ids != EXTERNAL) & (ids != PLANT))
            if np.any(bad):
                raise InputError(f"part {p}: edge {int(np.flatnonzero(bad)[0])} names {end} block {int(ids[bad][0])}, "
                                 f"outside the part's {nb} blocks")
        both = (edges["src"] == EXTERNAL) & (edges["dst"] == EXTERNAL)
        if np.any(both):
            raise InputError(f"part {p}: edge {int(np.flatnonzero(both)[0])} has neither end in the part")
        blocks_total += nb
        edges_total += int(np.count_nonzero(edges["dst"] != EXTERNAL))
        rows.append(boundary_rows(p, edges))
    matched = match_boundary(rows)
    for key in ("key", "src_part", "src", "dst_part", "dst", "through"):
        if key not in bnd or not np.array_equal(np.sort(matched["key"]), np.sort(bnd["key"])):
            raise InputError(f"{folder / MANIFEST}: the boundary links differ from those the shards name")
    order = np.argsort(bnd["key"])
    for key in ("src_part", "src", "dst_part", "dst", "through"):
        if not np.array_equal(bnd[key][order], matched[key]):
            raise InputError(f"{folder / MANIFEST}: boundary column {key!r} differs from the shards' ends")
    return {"parts": n_parts, "blocks": blocks_total, "edges": edges_total, "boundary": int(bnd["key"].size)}
