"""JSON export and import of a SignalGraph: an exact, columnar round trip (blocks, edges, the
plant matrices and the scalar metadata), so that a graph written to a file can be read back,
analysed and executed again.

Schema "mesocircuit.graph/1" (every index is 0-based)::

    {
      "schema": "mesocircuit.graph/1",
      "enums": {"kind":   ["SENSOR", "DIST_SENSOR", ...],   # code c stands for enums.kind[c]
                "role":   ["NONE", "DELTA", ...],
                "intent": ["FORWARD", "PREDICTIVE_IFP", ...]},
      "blocks": {"count": N,                  # every column below has N entries; block id = position
                 "kind": [code, ...], "node": [int, ...], "role": [code, ...],
                 "value": [float, ...], "index": [int, ...], "source": [int, ...],
                 "k": [int, ...], "lag": [int, ...]},
      "edges":  {"count": E,
                 "src": [...], "src_port": [...], "dst": [...], "dst_port": [...],
                 "sign": [+1 | -1, ...], "intent": [code, ...]},
      "meta":   {"method": "sls", "n_states": 8, ..., "tol": 1e-10,          # JSON scalars
                 "state_node": [int, ...], "actuator_node": [int, ...],       # small int arrays
                 "A": {"format": "coo", "shape": [n, n], "row": [...], "col": [...], "data": [...]},
                 "B": {"format": "coo", "shape": [n, m], ...}},   # read back as scipy csr_array
      "omitted_meta": ["maps"]               # meta entries with no JSON form (not read back)
    }

Columns, not one object per block, keep a graph of millions of blocks compact; the enum names are
stored once, and codes are mapped back by name, so a file stays readable if an enum gains members.
Ports are implied by the edges (each edge names its ports). Floats are written with repr, so they
read back bit for bit; a non-finite metadata float is written as {"nonfinite": "inf"} (or "-inf",
"nan") so that the file stays strict JSON.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from enum import IntEnum
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from mesocircuit.errors import GraphError, InputError
from mesocircuit.graph.ir import _BLOCK_DTYPES, _EDGE_DTYPES, BlockKind, EdgeClass, GraphBuilder, Role, SignalGraph

__all__ = ["SCHEMA", "graph_to_json", "graph_from_json", "write_graph_json", "read_graph_json",
           "atomic_write", "atomic_write_all", "check_output_path"]

SCHEMA = "mesocircuit.graph/1"

_BLOCK_COLUMNS = ("kind", "node", "role", "value", "index", "source", "k", "lag")
_EDGE_COLUMNS = ("src", "src_port", "dst", "dst_port", "sign", "intent")
_ENUMS: dict[str, type[IntEnum]] = {"kind": BlockKind, "role": Role, "intent": EdgeClass}
_ENUM_COLUMN = {("blocks", "kind"): "kind", ("blocks", "role"): "role", ("edges", "intent"): "intent"}
_SPARSE_META = ("A", "B")
_INT_ARRAY_META = ("state_node", "actuator_node")


# ------------------------------------------------------------------ export

def graph_to_json(graph: SignalGraph) -> dict:
    """The graph as a JSON-able dict (schema in the module docstring); json.dumps it as is."""
    if not isinstance(graph, SignalGraph):
        raise InputError(f"graph_to_json needs a SignalGraph (e.g. compile_maps(...).graph), "
                         f"got {type(graph).__name__}")
    value = graph.value
    if not np.all(np.isfinite(value)):
        b = int(np.flatnonzero(~np.isfinite(value))[0])
        raise InputError(f"block {b} ({graph.block_name(b)}) has the non-finite value {value[b]}; "
                         f"JSON has no exact form for it: fix the graph before exporting")
    blocks = {"count": graph.n_blocks}
    blocks.update({c: getattr(graph, c).tolist() for c in _BLOCK_COLUMNS})
    edges = {"count": graph.n_edges}
    edges.update({c: getattr(graph, c).tolist() for c in _EDGE_COLUMNS})
    meta, omitted = _meta_to_json(graph.meta)
    out = {
        "schema": SCHEMA,
        "enums": {name: [enum(code).name for code in range(len(enum))] for name, enum in _ENUMS.items()},
        "blocks": blocks,
        "edges": edges,
        "meta": meta,
    }
    if omitted:
        out["omitted_meta"] = omitted
    return out


def _meta_to_json(meta: Mapping) -> tuple[dict, list[str]]:
    out, omitted = {}, []
    for key, val in meta.items():
        if key in _SPARSE_META and _is_matrix(val):
            out[key] = _matrix_to_json(val)
        elif key in _INT_ARRAY_META and isinstance(val, (np.ndarray, list, tuple)):
            out[key] = np.asarray(val, dtype=np.int64).tolist()
        elif _is_scalar(val):
            out[key] = _scalar_to_json(val)
        else:
            omitted.append(str(key))
    return out, sorted(omitted)


def _is_matrix(val) -> bool:
    return sp.issparse(val) or (isinstance(val, np.ndarray) and val.ndim == 2)


def _matrix_to_json(mat) -> dict:
    coo = sp.coo_array(mat)
    if not np.all(np.isfinite(coo.data)):
        raise InputError("a plant matrix (A or B) contains NaN or inf; JSON cannot carry it exactly")
    return {"format": "coo", "shape": [int(s) for s in coo.shape], "row": coo.row.astype(np.int64).tolist(),
            "col": coo.col.astype(np.int64).tolist(), "data": coo.data.astype(np.float64).tolist()}


def _is_scalar(val) -> bool:
    return val is None or isinstance(val, (bool, int, float, str, np.bool_, np.integer, np.floating))


def _scalar_to_json(val):
    if isinstance(val, np.generic):
        val = val.item()
    if isinstance(val, float) and not math.isfinite(val):
        return {"nonfinite": repr(val)}  # 'inf', '-inf' or 'nan'
    return val


def write_graph_json(graph: SignalGraph, path) -> Path:
    """Write the graph as compact JSON to `path`, atomically (a reader never sees half a file)."""
    text = json.dumps(graph_to_json(graph), separators=(",", ":"), allow_nan=False)
    return atomic_write(path, text.encode("utf-8"))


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


# ------------------------------------------------------------------ import

def read_graph_json(path) -> SignalGraph:
    """Read a graph written by write_graph_json."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"no graph file at {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the graph file {path}: {exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path} is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from exc
    return graph_from_json(data)


def graph_from_json(d) -> SignalGraph:
    """The SignalGraph that graph_to_json(graph) describes (identical arrays and metadata, less the
    entries listed in 'omitted_meta'). A malformed document raises InputError naming the key."""
    if not isinstance(d, Mapping):
        raise InputError(f"a graph JSON document is an object with a 'schema' key, got {type(d).__name__}")
    schema = _require(d, "schema", "")
    if schema != SCHEMA:
        raise InputError(f"key 'schema' is {schema!r}, but this version reads only {SCHEMA!r}; "
                         f"re-export the graph with this version of mesocircuit")
    enums = _require_mapping(d, "enums", "")
    decoders = {name: _enum_decoder(enums, name) for name in _ENUMS}
    blocks = _read_columns(d, "blocks", _BLOCK_COLUMNS, _BLOCK_DTYPES, decoders)
    edges = _read_columns(d, "edges", _EDGE_COLUMNS, _EDGE_DTYPES, decoders)
    meta = _meta_from_json(_require_mapping(d, "meta", ""))
    _check_consistency(blocks, meta)
    builder = GraphBuilder(meta=meta)
    builder.add_blocks(**blocks)
    builder.connect_many(**edges)
    try:
        return builder.build()
    except GraphError as exc:
        raise InputError(f"the JSON graph is not a valid signal-flow graph: {exc}") from exc


def _require(d: Mapping, key: str, where: str):
    if key not in d:
        full = f"{where}.{key}" if where else key
        raise InputError(f"the graph JSON is missing key '{full}' (schema {SCHEMA}; see "
                         f"mesocircuit.graph.export_json)")
    return d[key]


def _require_mapping(d: Mapping, key: str, where: str) -> Mapping:
    val = _require(d, key, where)
    if not isinstance(val, Mapping):
        full = f"{where}.{key}" if where else key
        raise InputError(f"key '{full}' of the graph JSON must be an object, got {type(val).__name__}")
    return val


def _enum_decoder(enums: Mapping, name: str) -> np.ndarray:
    """Lookup table: file code -> this version's enum value."""
    names = _require(enums, name, "enums")
    enum = _ENUMS[name]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise InputError(f"key 'enums.{name}' must be a list of names such as {[m.name for m in enum][:3]}")
    known = {m.name: int(m) for m in enum}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise InputError(f"key 'enums.{name}' names {unknown[0]!r}, which this version does not know "
                         f"(known: {', '.join(known)})")
    return np.array([known[n] for n in names], dtype=np.int64)


def _read_columns(d: Mapping, section: str, columns, dtypes, decoders) -> dict:
    table = _require_mapping(d, section, "")
    count = _require(table, "count", section)
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise InputError(f"key '{section}.count' must be a whole number >= 0, got {count!r}")
    out = {}
    for col in columns:
        key = f"{section}.{col}"
        raw = _require(table, col, section)
        if not isinstance(raw, list):
            raise InputError(f"key '{key}' must be a list, got {type(raw).__name__}")
        if len(raw) != count:
            raise InputError(f"key '{key}' has {len(raw)} entries but '{section}.count' is {count}")
        dtype = np.dtype(dtypes[col])
        enum_name = _ENUM_COLUMN.get((section, col))
        if enum_name is not None:
            codes = _as_ints(raw, key)
            table_ = decoders[enum_name]
            if codes.size and (codes.min() < 0 or codes.max() >= table_.size):
                raise InputError(f"key '{key}' holds code {int(codes[(codes < 0) | (codes >= table_.size)][0])}, "
                                 f"but 'enums.{enum_name}' lists only {table_.size} names")
            out[col] = table_[codes].astype(dtype)
        elif dtype.kind == "f":
            out[col] = _as_floats(raw, key)
        else:
            ints = _as_ints(raw, key)
            info = np.iinfo(dtype)
            if ints.size and (ints.min() < info.min or ints.max() > info.max):
                raise InputError(f"key '{key}' holds a value outside {info.min}..{info.max}")
            out[col] = ints.astype(dtype)
    return out


def _as_ints(raw: list, key: str) -> np.ndarray:
    if not raw:
        return np.zeros(0, dtype=np.int64)
    arr = _array(raw)
    if arr.ndim != 1 or arr.dtype.kind not in "iu":
        bad = next((v for v in raw if isinstance(v, bool) or not isinstance(v, int)), None)
        found = f"found {bad!r}" if bad is not None else "found a number too large for 64 bits"
        raise InputError(f"key '{key}' must hold whole numbers, {found}")
    return arr.astype(np.int64, copy=False)


def _as_floats(raw: list, key: str) -> np.ndarray:
    if not raw:
        return np.zeros(0, dtype=np.float64)
    arr = _array(raw)
    if arr.ndim != 1 or arr.dtype.kind not in "iuf":
        bad = next((v for v in raw if isinstance(v, bool) or not isinstance(v, (int, float))), None)
        raise InputError(f"key '{key}' must hold numbers, found {bad!r}")
    arr = arr.astype(np.float64, copy=False)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"key '{key}' holds NaN or inf at position {int(np.flatnonzero(~np.isfinite(arr))[0])}")
    return arr


def _array(raw: list) -> np.ndarray:
    """The list as one NumPy array; ragged entries give an empty object array (rejected by the caller)."""
    try:
        return np.array(raw)
    except (ValueError, TypeError, OverflowError):
        return np.empty(0, dtype=object)


def _meta_from_json(meta: Mapping) -> dict:
    out = {}
    for key, val in meta.items():
        where = f"meta.{key}"
        if key in _SPARSE_META and val is not None:
            out[key] = _matrix_from_json(val, where)
        elif key in _INT_ARRAY_META:
            if not isinstance(val, list):
                raise InputError(f"key '{where}' must be a list of whole numbers")
            out[key] = _as_ints(val, where)
        elif isinstance(val, Mapping):
            if set(val) != {"nonfinite"} or val["nonfinite"] not in ("inf", "-inf", "nan"):
                raise InputError(f"key '{where}' must be a number, a string, true/false, null or "
                                 f'{{"nonfinite": "inf" | "-inf" | "nan"}}')
            out[key] = float(val["nonfinite"])
        elif isinstance(val, list):
            raise InputError(f"key '{where}' is a list; only {', '.join(_INT_ARRAY_META + _SPARSE_META)} "
                             f"may hold arrays")
        else:
            out[key] = val
    return out


_COUNT_META = ("n_states", "n_inputs", "n_nodes", "horizon")
_METHODS = ("sls", "mdesign", "lqr")


def _check_consistency(blocks: dict, meta: dict) -> None:
    """Cross-checks a hand-edited file can break and the IR cannot see on its own: the counts in
    meta, the node maps and plant matrices against them, and every block's node, source and index
    against the counts (so that no pass later indexes outside the plant)."""
    for key in _COUNT_META:
        val = meta.get(key)
        if val is not None and (isinstance(val, bool) or not isinstance(val, int) or not 0 <= val < 2**31):
            raise InputError(f"key 'meta.{key}' must be a whole number in 0..{2**31 - 1}, got {val!r}")
    method = meta.get("method")
    if method is not None and method not in _METHODS:
        raise InputError(f"key 'meta.method' is {method!r}; it must be one of {', '.join(_METHODS)}")
    n, m, nodes = meta.get("n_states"), meta.get("n_inputs"), meta.get("n_nodes")
    for key, length in (("state_node", n), ("actuator_node", m)):
        arr = meta.get(key)
        if arr is None:
            continue
        if length is not None and arr.size != length:
            raise InputError(f"key 'meta.{key}' has {arr.size} entries, but 'meta.{'n_states' if key == 'state_node' else 'n_inputs'}' "
                             f"is {length}")
        if nodes is not None and arr.size and (arr.min() < 0 or arr.max() >= nodes):
            raise InputError(f"key 'meta.{key}' names a node outside 0..{nodes - 1} ('meta.n_nodes' is {nodes})")
    for key, shape in (("A", (n, n)), ("B", (n, m))):
        mat = meta.get(key)
        if mat is not None and None not in shape and tuple(mat.shape) != shape:
            raise InputError(f"key 'meta.{key}' has shape {list(mat.shape)}, but n_states / n_inputs say {list(shape)}")
    kind, node, role = blocks["kind"], blocks["node"].astype(np.int64), blocks["role"]
    plant = kind == BlockKind.PLANT
    if nodes is not None:
        bad = (~plant & ((node < 0) | (node >= nodes))) | (plant & (node != -1))
        if np.any(bad):
            b = int(np.flatnonzero(bad)[0])
            raise InputError(f"key 'blocks.node' puts block {b} at node {node[b]}, outside 0..{nodes - 1} "
                             f"('meta.n_nodes' is {nodes}; the plant block sits at node -1)")
    if n is not None:
        source = blocks["source"].astype(np.int64)
        if source.size and (source.min() < -1 or source.max() >= n):
            b = int(np.flatnonzero((source < -1) | (source >= n))[0])
            raise InputError(f"key 'blocks.source' gives block {b} source state {source[b]}, outside "
                             f"-1..{n - 1} ('meta.n_states' is {n})")
    if n is not None and m is not None:
        index = blocks["index"].astype(np.int64)
        on_inputs = (kind == BlockKind.ACTUATOR) | np.isin(role, [Role.U, Role.M_GAIN, Role.K_GAIN])
        limit = np.where(on_inputs, m, n)
        bad = (index < -1) | (index >= limit)
        if np.any(bad):
            b = int(np.flatnonzero(bad)[0])
            raise InputError(f"key 'blocks.index' gives block {b} index {index[b]}, outside 0..{limit[b] - 1}")


def _matrix_from_json(val, where: str) -> sp.csr_array:
    if not isinstance(val, Mapping):
        raise InputError(f"key '{where}' must be an object with format, shape, row, col, data")
    fmt = _require(val, "format", where)
    if fmt != "coo":
        raise InputError(f"key '{where}.format' is {fmt!r}; only 'coo' (row, col, data triplets) is read")
    shape = _require(val, "shape", where)
    if (not isinstance(shape, list) or len(shape) != 2
            or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in shape)):
        raise InputError(f"key '{where}.shape' must be [rows, cols], got {shape!r}")
    parts = {}
    for name in ("row", "col", "data"):
        raw = _require(val, name, where)
        if not isinstance(raw, list):
            raise InputError(f"key '{where}.{name}' must be a list")
        parts[name] = _as_floats(raw, f"{where}.{name}") if name == "data" else _as_ints(raw, f"{where}.{name}")
    row, col, data = parts["row"], parts["col"], parts["data"]
    if not row.size == col.size == data.size:
        raise InputError(f"keys '{where}.row', '.col' and '.data' must have the same length "
                         f"(got {row.size}, {col.size}, {data.size})")
    for name, idx, limit in (("row", row, shape[0]), ("col", col, shape[1])):
        if idx.size and (idx.min() < 0 or idx.max() >= limit):
            raise InputError(f"key '{where}.{name}' holds an index outside 0..{limit - 1}")
    return sp.csr_array((data, (row, col)), shape=tuple(shape))
