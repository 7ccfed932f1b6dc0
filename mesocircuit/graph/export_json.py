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
      "omitted_meta": ["maps"]               # never in a file: the closed-loop maps
    }

"meta" holds the graph's PlantInfo (n_states, n_inputs, n_nodes, state_node, actuator_node, A, B;
the sizes are required) and, for a compiled graph, its Provenance (method, horizon, fir, locality,
comm_speed, act_delay, sense_delay, tol, gains_dropped, realization_error; null where the problem
had none, e.g. locality null = no locality; a file written before sense_delay was recorded reads
back with it null; `realization` ("wires", "broadcast", "plant-model") only when the graph is not its
method's default realization, so a patch graph's file is what it always was). The closed-loop maps are not written ("omitted_meta"), so a graph read
back reports the map-dependent facts (allowed counts, realization check, truncation residual) as
unavailable.

An output-feedback graph (conventions section 9; meta.realization "output-feedback") is written the same way,
its enums.role listing the roles it uses beyond the state-feedback ones: BETA (the beta summer of state
`index`), Y (the measurement summer y_q, q = `index`; its node is the sensor's), C_GAIN (C[q, j]: `index` q,
`source` j), N_GAIN / L_GAIN (gains on y_q, `source` q), Y_LINE (delay cells of y_q) and Y_LINK (a link
carrying y_q between nodes: sensor sharing; its edges have intent FORWARD), beside LINE / LINK (beta_j;
intent COMMUNICATIVE_IFP) and R_GAIN / M_GAIN on beta. So C, the sensors' nodes and the four gain
families read back from the file, and the graph executes again (analysis/outfb.py); only the maps stay out.

Columns, not one object per block, keep a graph of millions of blocks compact; the enum names are
stored once, and codes are mapped back by name, so a file stays readable if an enum gains members.
Ports are implied by the edges (each edge names its ports). Floats are written with repr, so they
read back bit for bit; a non-finite metadata float is written as {"nonfinite": "inf"} (or "-inf",
"nan") so that the file stays strict JSON.

Reading is bounded: only a regular file of at most MAX_GRAPH_JSON_BYTES, and no more than a tenth of
the memory available (parsed JSON takes about ten times its text); nesting deeper than the parser
follows, a block id written as true/false, and plant sizes beyond MAX_GRAPH_STATES (the plant's
matrices are built with that many rows) are refused naming the key, before anything large is built.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from itertools import repeat
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from mesocircuit.io.atomic import atomic_write
from mesocircuit.io.bounded_read import read_bounded
from mesocircuit.core.display import EXCERPT_CHARS, display_path, excerpt
from mesocircuit.core.errors import GraphError, InputError
from mesocircuit.graph.ir import BLOCK_DTYPES, EDGE_DTYPES, BlockKind, EdgeClass, GraphBuilder, Role, SignalGraph
from mesocircuit.graph.kinds import kind_names, listed_kind_names
from mesocircuit.graph.meta import PlantInfo, Provenance

__all__ = ["SCHEMA", "graph_to_json", "graph_from_json", "write_graph_json", "read_graph_json",
           "MAX_GRAPH_JSON_BYTES", "MAX_GRAPH_STATES"]

SCHEMA = "mesocircuit.graph/1"
# the largest graph JSON read (about 4 x 10^7 blocks and edges), and the memory parsing takes per byte
MAX_GRAPH_JSON_BYTES = 2 * 2**30
_JSON_MEMORY_FACTOR = 10
# the most states, inputs or nodes a graph file's plant may declare (10 x the largest plant a spec
# makes): the plant matrices are built as CSR arrays with that many rows
MAX_GRAPH_STATES = 10**7

_BLOCK_COLUMNS = ("kind", "node", "role", "value", "index", "source", "k", "lag")
_EDGE_COLUMNS = ("src", "src_port", "dst", "dst_port", "sign", "intent")
# name lists by code; block kinds come from the kind table (graph/kinds.py), so registered kinds count
_ENUMS = {"kind": kind_names, "role": lambda: [m.name for m in Role], "intent": lambda: [m.name for m in EdgeClass]}
_ENUM_COLUMN = {("blocks", "kind"): "kind", ("blocks", "role"): "role", ("edges", "intent"): "intent"}
_SPARSE_META = ("A", "B")
_INT_ARRAY_META = ("state_node", "actuator_node")
_SIZE_META = ("n_states", "n_inputs", "n_nodes")
_PLANT_META = _SIZE_META + _INT_ARRAY_META + _SPARSE_META
_PROVENANCE_META = ("method", "horizon", "fir", "locality", "comm_speed", "act_delay", "sense_delay", "tol",
                    "gains_dropped", "realization_error")
# written only when set: a graph of its method's default realization (patch) writes the file it always did
_OPTIONAL_PROVENANCE_META = ("realization", "locality_graph")
# what a file never carries (the closed-loop maps travel beside the graph, in CompiledController)
_NEVER_WRITTEN = ["maps"]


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
    out = {
        "schema": SCHEMA,
        "enums": _enums_of(graph),
        "blocks": blocks,
        "edges": edges,
        "meta": _meta_to_json(graph.plant, graph.provenance),
        "omitted_meta": list(_NEVER_WRITTEN),
    }
    return out


def _meta_to_json(plant: PlantInfo, provenance: Provenance) -> dict:
    out = {}
    for key in _PLANT_META:
        val = getattr(plant, key)
        if val is None:
            continue
        if key in _SPARSE_META:
            out[key] = _matrix_to_json(val)
        elif key in _INT_ARRAY_META:
            out[key] = val.tolist()
        else:
            out[key] = int(val)
    if plant.node_labels is not None:   # written only when the user named the nodes
        out["node_labels"] = list(plant.node_labels)
    if provenance.known:   # an unknown provenance writes nothing (null would read as "no locality")
        out.update({key: _scalar_to_json(getattr(provenance, key)) for key in _PROVENANCE_META})
        out.update({key: getattr(provenance, key) for key in _OPTIONAL_PROVENANCE_META
                    if getattr(provenance, key) is not None})
    return out


def _matrix_to_json(mat) -> dict:
    coo = sp.coo_array(mat)
    if not np.all(np.isfinite(coo.data)):
        raise InputError("a plant matrix (A or B) contains NaN or inf; JSON cannot carry it exactly")
    return {"format": "coo", "shape": [int(s) for s in coo.shape], "row": coo.row.astype(np.int64).tolist(),
            "col": coo.col.astype(np.int64).tolist(), "data": coo.data.astype(np.float64).tolist()}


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


# ------------------------------------------------------------------ import

def read_graph_json(path) -> SignalGraph:
    """Read a graph written by write_graph_json (bounds in the module docstring)."""
    from mesocircuit.core.memory import available_memory

    path = Path(path)
    shown = display_path(path)
    if not path.exists() and not path.is_symlink():
        raise InputError(f"no graph file at {shown}")
    limit = min(MAX_GRAPH_JSON_BYTES, available_memory() // _JSON_MEMORY_FACTOR)
    raw = read_bounded(path, limit, "graph file", f"parsing it needs about {_JSON_MEMORY_FACTOR} times its size "
                                                  f"in memory")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"graph file {shown} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    del raw
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{shown} is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except RecursionError:
        raise InputError(f"{shown} nests JSON arrays or objects too deeply to be read; a graph JSON is at most "
                         f"four levels deep (write it with 'mesocircuit compile --graph-json')") from None
    except ValueError as exc:   # an integer beyond Python's int-str conversion limit (sys.get_int_max_str_digits)
        raise InputError(f"{shown} holds an integer of more than {sys.get_int_max_str_digits()} digits, or another "
                         f"value JSON cannot give ({excerpt(str(exc))}); no field of a graph JSON needs more than 19 "
                         f"digits (64 bits): fix that field or re-export the graph with 'mesocircuit compile "
                         f"--graph-json'") from None
    try:
        return graph_from_json(data)
    except InputError as exc:
        raise InputError(f"{shown}: {exc}") from None


def graph_from_json(d) -> SignalGraph:
    """The SignalGraph that graph_to_json(graph) describes (identical arrays and metadata, less the
    entries listed in 'omitted_meta'). A malformed document raises InputError naming the key."""
    if not isinstance(d, Mapping):
        raise InputError(f"a graph JSON document is an object with a 'schema' key, got {type(d).__name__}")
    schema = _require(d, "schema", "")
    if schema != SCHEMA:
        raise InputError(f"key 'schema' is {_show(schema)}, but this version reads only {SCHEMA!r}; "
                         f"re-export the graph with this version of mesocircuit")
    enums = _require_mapping(d, "enums", "")
    decoders = {name: _enum_decoder(enums, name) for name in _ENUMS}
    blocks = _read_columns(d, "blocks", _BLOCK_COLUMNS, BLOCK_DTYPES, decoders)
    if "SENSE" not in enums["kind"]:   # written before sensing was its own kind: a LINK with role SENSE
        blocks["kind"][(blocks["kind"] == BlockKind.LINK) & (blocks["role"] == Role.SENSE)] = BlockKind.SENSE
    edges = _read_columns(d, "edges", _EDGE_COLUMNS, EDGE_DTYPES, decoders)
    _check_ports(edges)
    plant, provenance = _meta_from_json(_require_mapping(d, "meta", ""))
    builder = GraphBuilder(plant, provenance)
    builder.add_blocks(**blocks)
    builder.connect_many(**edges)
    try:
        return builder.build()
    except GraphError as exc:
        if exc.key is not None:   # a block column disagrees with the metadata
            raise InputError(f"key 'blocks.{exc.key}': {exc}") from exc
        raise InputError(f"the JSON graph is not a valid signal-flow graph: {exc}") from exc


def _check_ports(edges: dict) -> None:
    """Ports are bounded before the builder numbers summer inputs (port + 1 must not overflow): a file
    written by this package holds ports 0..E (E edges: a summer has at most E inputs; the plant's ports
    are checked against its sizes later)."""
    limit = max(int(edges["src"].size), 2 * MAX_GRAPH_STATES)
    for col in ("src_port", "dst_port"):
        ports = edges[col]
        bad = (ports < 0) | (ports > limit)
        if np.any(bad):
            e = int(np.flatnonzero(bad)[0])
            raise InputError(f"key 'edges.{col}' holds port {int(ports[e])} at edge {e}; ports are whole numbers "
                             f"from 0 up to the number of edges (a summer's inputs) or of the plant's ports; fix it "
                             f"or re-export the graph with 'mesocircuit compile --graph-json'")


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


def _enums_of(graph) -> dict:
    """The name lists a file carries; kinds beyond the legacy ones and roles beyond the state-feedback
    ones only when the graph uses them (so files without them stay as they were)."""
    from mesocircuit.graph.kinds import LEGACY_ROLES

    enums = {name: names() for name, names in _ENUMS.items()}
    enums["kind"] = listed_kind_names(graph.kind)   # SENSE and registered kinds only where the graph has them
    enums["role"] = enums["role"][:max(LEGACY_ROLES, int(graph.role.max(initial=0)) + 1)]
    return enums


def _enum_decoder(enums: Mapping, name: str) -> np.ndarray:
    """Lookup table: file code -> this version's enum value."""
    names = _require(enums, name, "enums")
    ours = _ENUMS[name]()
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise InputError(f"key 'enums.{name}' must be a list of names such as {ours[:3]}")
    known = {n: code for code, n in enumerate(ours)}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise InputError(f"key 'enums.{name}' names {_show(unknown[0])}, which this version does not know "
                         f"(known: {', '.join(known)})")
    return np.array([known[n] for n in names], dtype=np.int64)


def _read_columns(d: Mapping, section: str, columns, dtypes, decoders) -> dict:
    table = _require_mapping(d, section, "")
    count = _require(table, "count", section)
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise InputError(f"key '{section}.count' must be a whole number >= 0, got {_show(count)}")
    if section == "blocks" and count == 0:
        raise InputError("key 'blocks.count' is 0: the graph has no blocks; export a compiled graph with "
                         "'mesocircuit compile SPEC --graph-json FILE'")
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


def _show(value) -> str:
    """A value from the file as a message shows it: JSON spelling for true/false/null, else a short
    escaped excerpt (a file's strings are not echoed whole)."""
    if value is None or isinstance(value, bool):
        return json.dumps(value)
    if isinstance(value, str):
        return excerpt(value)
    text = repr(value)   # numbers, lists, objects: repr escapes any string inside them
    return text if len(text) <= EXCERPT_CHARS else text[:EXCERPT_CHARS] + "..."


def _as_ints(raw: list, key: str) -> np.ndarray:
    if not raw:
        return np.zeros(0, dtype=np.int64)
    arr = _array(raw)
    # NumPy reads true/false among integers as 1/0: a boolean is never an index, so look for one
    if arr.ndim != 1 or arr.dtype.kind not in "iu" or any(map(isinstance, raw, repeat(bool))):
        at = next((i for i, v in enumerate(raw) if isinstance(v, bool) or not isinstance(v, int)), None)
        found = (f"found {_show(raw[at])} at position {at}" if at is not None
                 else "found a number too large for 64 bits")
        raise InputError(f"key '{key}' must hold whole numbers, {found}")
    return arr.astype(np.int64, copy=False)


def _as_floats(raw: list, key: str) -> np.ndarray:
    if not raw:
        return np.zeros(0, dtype=np.float64)
    arr = _array(raw)
    # NumPy reads true/false among numbers as 1.0/0.0: a boolean is never a gain or a latency
    if arr.ndim != 1 or arr.dtype.kind not in "iuf" or any(map(isinstance, raw, repeat(bool))):
        at = next((i for i, v in enumerate(raw) if isinstance(v, bool) or not isinstance(v, (int, float))
                   or (isinstance(v, int) and not -2**63 <= v < 2**63)), None)
        found = f"found {_show(raw[at])} at position {at}" if at is not None else "found a ragged entry"
        raise InputError(f"key '{key}' must hold numbers, {found}")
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


def _meta_from_json(meta: Mapping) -> tuple[PlantInfo, Provenance]:
    known = _PLANT_META + ("node_labels",) + _PROVENANCE_META + _OPTIONAL_PROVENANCE_META
    unknown = sorted(set(meta) - set(known))
    if unknown:
        raise InputError(f"key 'meta.{unknown[0]}' is not a metadata field of schema {SCHEMA} "
                         f"(known: {', '.join(known)})")
    for key in _SIZE_META:
        size = _require(meta, key, "meta")
        if isinstance(size, bool) or not isinstance(size, int) or size < 0:
            raise InputError(f"key 'meta.{key}' must be a whole number >= 0, got {_show(size)}")
        if size > MAX_GRAPH_STATES:
            raise InputError(f"key 'meta.{key}' is {size:,}, more than the {MAX_GRAPH_STATES:,} a graph file's "
                             f"plant may have")
    plant, prov = {}, {}
    for key, val in meta.items():
        where = f"meta.{key}"
        if key in _SPARSE_META:
            rows = meta["n_states"]
            cols = meta["n_states"] if key == "A" else meta["n_inputs"]
            plant[key] = None if val is None else _matrix_from_json(val, where, rows, cols)
        elif key in _INT_ARRAY_META:
            if not isinstance(val, list):
                raise InputError(f"key '{where}' must be a list of whole numbers")
            plant[key] = _as_ints(val, where)
        elif key == "node_labels":
            if not isinstance(val, list) or not all(isinstance(v, str) and len(v) <= 256 for v in val):
                raise InputError(f"key '{where}' must be a list of node names (strings of at most 256 characters)")
            plant[key] = tuple(val)
        elif isinstance(val, list):
            raise InputError(f"key '{where}' is a list; only {', '.join(_INT_ARRAY_META + _SPARSE_META)} "
                             f"may hold arrays")
        elif isinstance(val, Mapping):
            if set(val) != {"nonfinite"} or val["nonfinite"] not in ("inf", "-inf", "nan"):
                raise InputError(f"key '{where}' must be a number, a string, true/false, null or "
                                 f'{{"nonfinite": "inf" | "-inf" | "nan"}}')
            (plant if key in _PLANT_META else prov)[key] = float(val["nonfinite"])
        else:
            (plant if key in _PLANT_META else prov)[key] = val
    if prov and "method" not in prov:
        _require(meta, "method", "meta")
    try:
        return PlantInfo(**plant), Provenance(**prov)
    except GraphError as exc:
        raise InputError(f"key 'meta.{exc.key}': {exc}") from exc


def _matrix_from_json(val, where: str, rows, cols) -> sp.csr_array:
    if not isinstance(val, Mapping):
        raise InputError(f"key '{where}' must be an object with format, shape, row, col, data")
    fmt = _require(val, "format", where)
    if fmt != "coo":
        raise InputError(f"key '{where}.format' is {_show(fmt)}; only 'coo' (row, col, data triplets) is read")
    shape = _require(val, "shape", where)
    if (not isinstance(shape, list) or len(shape) != 2
            or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in shape)):
        raise InputError(f"key '{where}.shape' must be [rows, cols], got {_show(shape)}")
    if shape != [rows, cols]:   # checked before the matrix (and its rows + 1 index array) is built
        raise InputError(f"key '{where}.shape' is {_show(shape)}, but meta.n_states / meta.n_inputs say "
                         f"{_show([rows, cols])}")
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
