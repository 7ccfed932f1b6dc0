"""TOML spec files: one file names the plant, the synthesis problem, the compile tolerance and the
output paths; `load_spec` / `parse_spec` turn it into a frozen `Spec` (Plant + SynthesisProblem).

Every complaint is a SpecError naming the key (``table.key``) and the line it sits on, so a user can
go straight to the mistake. A CLI that mixes a spec with flags calls `Spec.with_overrides`.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import networkx as nx
import numpy as np

from mesocircuit.compiler import DEFAULT_TOL as DEFAULT_COMPILE_TOL
from mesocircuit.errors import InputError, SpecError
from mesocircuit.synthesis.plant import Plant, chain, from_graph, grid, ring
from mesocircuit.synthesis.problem import SynthesisProblem
from mesocircuit.synthesis.solve import weight_matrices

__all__ = ["Spec", "load_spec", "parse_spec", "spec_from_options", "MAX_NODES", "PLANT_KINDS"]

# a spec may not ask for more network nodes than this (refused before anything is built)
MAX_NODES = 10**6


PLANT_KINDS = ("ring", "chain", "grid", "graph")
# which [plant] keys each kind understands (kind itself is always allowed)
_PLANT_KEYS = {
    "ring": ("nodes", "spectral_radius", "actuated"),
    "chain": ("nodes", "spectral_radius", "actuated"),
    "grid": ("rows", "cols", "spectral_radius", "actuated"),
    "graph": ("edges", "nodes", "spectral_radius", "actuated", "self_weight"),
}
_ALL_PLANT_KEYS = ("kind", "nodes", "rows", "cols", "spectral_radius", "actuated", "edges", "self_weight")
_SYNTHESIS_KEYS = tuple(f.name for f in fields(SynthesisProblem))
_COMPILE_KEYS = ("tol",)
_OUTPUT_KEYS = ("json", "dot", "svg", "maps")
_TABLES = {"plant": _ALL_PLANT_KEYS, "synthesis": _SYNTHESIS_KEYS, "compile": _COMPILE_KEYS,
           "output": _OUTPUT_KEYS}


@dataclass(frozen=True, eq=False)
class Spec:
    """A validated spec: the plant, the synthesis problem, the compile tolerance (relative to the
    largest gain) and the requested output paths (``json``, ``dot``, ``svg``, ``maps``; as written,
    relative paths are relative to the working directory). `source` says where it came from."""

    plant: Plant
    problem: SynthesisProblem
    compile_tol: float
    outputs: Mapping[str, Path]
    source: str
    tables: Mapping[str, Mapping[str, Any]] = field(repr=False, default_factory=lambda: MappingProxyType({}))
    _locator: "_Locator | None" = field(repr=False, default=None)

    def with_overrides(self, **overrides) -> "Spec":
        """A new Spec with some values replaced (a CLI's flags win over the file). Keys are the spec's
        own key names: plant keys (kind, nodes, rows, cols, spectral_radius, actuated, edges,
        self_weight), synthesis keys (method, horizon, locality, comm_speed, ...), ``tol`` (or
        ``compile_tol``) and output keys (json, dot, svg, maps). A value of None means "not given":
        the spec's value stays; to lift a bound write locality="none" or comm_speed="inf".
        Changing `kind` keeps only the plant keys the new kind understands."""
        changes = _route(overrides)
        if not any(changes.values()):
            return self
        tables = {name: dict(self.tables.get(name, {})) for name in _TABLES}
        new_kind = changes["plant"].get("kind")
        if isinstance(new_kind, str):
            new_kind = new_kind.strip().lower()
        if new_kind is not None and new_kind != tables["plant"].get("kind"):
            allowed = _PLANT_KEYS.get(new_kind, ())
            tables["plant"] = {k: v for k, v in tables["plant"].items() if k in allowed}
        for name, values in changes.items():
            tables[name].update(values)
        overridden = {f"{name}.{key}" for name, values in changes.items() for key in values}
        return _build(tables, self.source, self._locator, overridden)


def parse_spec(text: str, source: str = "<string>") -> Spec:
    """Parse spec text (TOML). Raises SpecError naming the key and line of the first problem."""
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise SpecError(f"{source} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    if not isinstance(text, str):
        raise SpecError(f"parse_spec needs the spec text as a string, got {type(text).__name__}")
    locator = _Locator(text)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _syntax_error(exc, text, locator, source) from None
    for name, value in data.items():
        if name not in _TABLES:
            if not isinstance(value, dict):
                home = [t for t, keys in _TABLES.items() if name in keys]
                hint = f"; put it under [{home[0]}]" if home else ""
                raise SpecError(f"key '{name}' sits outside any table{hint} (the tables are "
                                f"{', '.join(f'[{t}]' for t in _TABLES)})", key=name,
                                line=locator.key_line("", name))
            raise SpecError(f"unknown table [{name}] in {source}{_close_match(name, _TABLES)}; the tables are "
                            f"{', '.join(f'[{t}]' for t in _TABLES)}",
                            key=name, line=locator.table_line(name) or locator.key_line("", name))
        if not isinstance(value, dict):
            raise SpecError(f"'{name}' must be a table ([{name}] followed by key = value lines), "
                            f"got {_show(value)}", key=name, line=locator.key_line("", name))
        for key in value:
            if key not in _TABLES[name]:
                hint = _close_match(key, _TABLES[name])
                raise SpecError(f"unknown key '{key}' in [{name}]{hint}; allowed keys: "
                                f"{', '.join(_TABLES[name])}", key=f"{name}.{key}",
                                line=locator.key_line(name, key) or locator.table_line(f"{name}.{key}"))
    if "plant" not in data:
        raise SpecError(f"{source} has no [plant] table; add one, e.g. [plant] kind = \"ring\"",
                        key="plant")
    return _build(data, source, locator, overridden=set())


def load_spec(path) -> Spec:
    """Read and parse a spec file (UTF-8 TOML)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SpecError(f"cannot read spec file {path}: {exc.strerror or exc}") from None
    return parse_spec(raw, source=str(path))


def spec_from_options(source: str = "<options>", **options) -> Spec:
    """A Spec from keyword options alone (the same names as `Spec.with_overrides`), starting from
    the paper's ring and the library's default problem; None values are ignored."""
    base = {"plant": {"kind": "ring"}, "synthesis": {}, "compile": {}, "output": {}}
    changes = _route(options)
    if changes["plant"].get("kind", "ring") != "ring":
        base["plant"] = {}
    for name, values in changes.items():
        base[name].update(values)
    overridden = {f"{name}.{key}" for name, values in changes.items() for key in values}
    return _build(base, source, None, overridden)


# ---------------------------------------------------------------- building

def _route(options: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {name: {} for name in _TABLES}
    for key, value in options.items():
        if value is None:
            continue
        if key in ("tol", "compile_tol"):
            out["compile"]["tol"] = value
        elif key in _OUTPUT_KEYS:
            out["output"][key] = value
        elif key in _ALL_PLANT_KEYS:
            out["plant"][key] = value
        elif key in _SYNTHESIS_KEYS:
            out["synthesis"][key] = value
        else:
            known = _ALL_PLANT_KEYS + _SYNTHESIS_KEYS + ("tol",) + _OUTPUT_KEYS
            raise SpecError(f"unknown option '{key}'{_close_match(key, known)}; options are the spec keys: "
                            f"{', '.join(known)}", key=key)
    return out


class _Context:
    """Turns a (table, key) into a SpecError with the key's line, or a note that a flag set it."""

    def __init__(self, locator, overridden, source):
        self.locator, self.overridden, self.source = locator, overridden, source

    def error(self, table: str, key: str, message: str) -> SpecError:
        name = f"{table}.{key}"
        if name in self.overridden:
            return SpecError(f"{message} (value given as an override, not in {self.source})", key=name)
        line = None if self.locator is None else self.locator.key_line(table, key)
        return SpecError(message, key=name, line=line)


def _build(tables, source, locator, overridden) -> Spec:
    ctx = _Context(locator, overridden, source)
    plant_table = dict(tables.get("plant", {}))
    synth_table = dict(tables.get("synthesis", {}))
    compile_table = dict(tables.get("compile", {}))
    output_table = dict(tables.get("output", {}))
    plant = _build_plant(plant_table, ctx)
    problem = _build_problem(synth_table, plant, ctx)
    tol = _compile_tol(compile_table, ctx)
    outputs = {}
    for key, value in output_table.items():
        if key not in _OUTPUT_KEYS:
            raise ctx.error("output", key, f"unknown output '{key}'; outputs are {', '.join(_OUTPUT_KEYS)}")
        if not isinstance(value, (str, Path)) or not str(value).strip():
            raise ctx.error("output", key, f"{key} must be a file path (a non-empty string), got {_show(value)}")
        outputs[key] = Path(value)
    frozen = MappingProxyType({"plant": MappingProxyType(plant_table), "synthesis": MappingProxyType(synth_table),
                               "compile": MappingProxyType(compile_table),
                               "output": MappingProxyType(output_table)})
    return Spec(plant=plant, problem=problem, compile_tol=tol, outputs=MappingProxyType(outputs), source=source,
                tables=frozen, _locator=locator)


def _build_plant(table: dict, ctx: _Context) -> Plant:
    if "kind" not in table:
        raise ctx.error("plant", "kind", f"[plant] needs kind = one of {', '.join(repr(k) for k in PLANT_KINDS)}")
    kind = table["kind"]
    if not isinstance(kind, str) or kind.strip().lower() not in PLANT_KINDS:
        raise ctx.error("plant", "kind", f"kind must be one of {', '.join(repr(k) for k in PLANT_KINDS)}, "
                                         f"got {_show(kind)}")
    kind = kind.strip().lower()
    for key in table:
        if key != "kind" and key not in _PLANT_KEYS[kind]:
            raise ctx.error("plant", key, f"key '{key}' does not apply to kind '{kind}' (it understands "
                                          f"{', '.join(_PLANT_KEYS[kind])}); remove it")
    get = table.get
    radius_default = None if kind == "graph" else 1.8
    radius = get("spectral_radius", radius_default)
    if radius is not None:
        _number(ctx, "plant", "spectral_radius", radius)
    actuated = get("actuated", "all" if kind == "graph" else "even")
    _actuated_type(ctx, actuated)
    try:
        if kind in ("ring", "chain"):
            n = get("nodes", 8)
            _integer(ctx, "plant", "nodes", n)
            _size_guard(ctx, "nodes", n, f"nodes = {n}")
            build = ring if kind == "ring" else chain
            return build(n, spectral_radius=radius, actuated=actuated)
        if kind == "grid":
            if "rows" not in table:
                raise ctx.error("plant", "rows", "a grid needs rows = <int> (and optionally cols = <int>)")
            rows = get("rows")
            _integer(ctx, "plant", "rows", rows)
            cols = get("cols", rows)
            _integer(ctx, "plant", "cols", cols)
            if rows > 0 and cols > 0:
                # blame the larger dimension: that is the one to shrink
                _size_guard(ctx, "cols" if "cols" in table and cols > rows else "rows", rows * cols,
                            f"rows x cols = {rows} x {cols} = {rows * cols}")
            return grid(rows, cols, spectral_radius=radius, actuated=actuated)
        graph = _edge_graph(table, ctx)
        kwargs = {}
        if "self_weight" in table:
            _number(ctx, "plant", "self_weight", table["self_weight"])
            if not math.isfinite(table["self_weight"]):
                raise ctx.error("plant", "self_weight", f"self_weight must be finite, got {table['self_weight']}")
            kwargs["self_weight"] = float(table["self_weight"])
        return from_graph(graph, actuated=actuated, spectral_radius=radius, **kwargs)
    except SpecError:
        raise
    except InputError as exc:
        raise ctx.error("plant", _blame_plant(str(exc), kind), str(exc)) from None


def _blame_plant(message: str, kind: str) -> str:
    text = message.lower()
    for word, key in (("actuat", "actuated"), ("spectral radius", "spectral_radius"), ("nilpotent", "spectral_radius"),
                      ("edge", "edges"), ("grid rows", "rows"), ("grid cols", "cols"),
                      ("a grid needs", "rows"), ("nodes", "nodes"), ("topology", "edges")):
        if word in text:
            if key == "edges" and kind != "graph":
                continue
            return key
    return "kind"


def _edge_graph(table: dict, ctx: _Context) -> nx.Graph:
    n_nodes = table.get("nodes")
    if n_nodes is not None:
        _integer(ctx, "plant", "nodes", n_nodes)
        if n_nodes < 1:
            raise ctx.error("plant", "nodes", f"nodes must be >= 1 for a graph, got {n_nodes}")
        _size_guard(ctx, "nodes", n_nodes, f"nodes = {n_nodes}")
    edges = table.get("edges")
    if edges is None:
        raise ctx.error("plant", "edges", "kind = 'graph' needs edges = [[i, j, weight], ...] (0-based node "
                                          "indices; the weight is optional and defaults to 1)")
    if not isinstance(edges, (list, tuple)):
        raise ctx.error("plant", "edges", f"edges must be a list of [i, j] or [i, j, weight] entries, "
                                          f"got {_show(edges)}")
    graph = nx.Graph()
    if n_nodes is not None:
        graph.add_nodes_from(range(n_nodes))
    for idx, edge in enumerate(edges):
        where = f"edges[{idx}] = {_show(edge)}"
        if not isinstance(edge, (list, tuple)) or len(edge) not in (2, 3):
            raise ctx.error("plant", "edges", f"{where}: each edge must be [i, j] or [i, j, weight]")
        for end in edge[:2]:
            if isinstance(end, bool) or not isinstance(end, (int, np.integer)) or end < 0:
                raise ctx.error("plant", "edges", f"{where}: node indices must be integers >= 0, got {_show(end)}")
            if end >= MAX_NODES:
                raise ctx.error("plant", "edges", f"{where}: node {_show(end)} is beyond the {MAX_NODES:,} nodes a "
                                                  f"spec may ask for")
            if n_nodes is not None and end >= n_nodes:
                raise ctx.error("plant", "edges", f"{where}: node {end} is out of range; nodes = {n_nodes} "
                                                  f"means nodes 0..{n_nodes - 1}")
        weight = edge[2] if len(edge) == 3 else 1.0
        if (isinstance(weight, bool) or not isinstance(weight, (int, float))
                or (isinstance(weight, int) and abs(weight) >= _INT_LIMIT) or not math.isfinite(weight)):
            raise ctx.error("plant", "edges", f"{where}: the weight must be a finite number, got {_show(weight)}")
        graph.add_edge(int(edge[0]), int(edge[1]), weight=float(weight))
        if graph.number_of_nodes() > MAX_NODES:
            raise ctx.error("plant", "edges", f"the edge list names more than {MAX_NODES:,} nodes; that is "
                                              f"beyond what a spec may ask for")
    if graph.number_of_nodes() == 0:
        raise ctx.error("plant", "edges", "the edge list is empty and nodes is not given: the topology has no "
                                          "nodes; list at least one edge")
    if n_nodes is None:
        missing = set(range(max(graph.nodes) + 1)) - set(graph.nodes)
        if missing:
            raise ctx.error("plant", "edges", f"node(s) {sorted(missing)[:5]} appear in no edge; indices must "
                                              f"cover 0..{max(graph.nodes)}, or give nodes = N to allow isolated "
                                              f"nodes")
    return graph


def _build_problem(table: dict, plant: Plant, ctx: _Context) -> SynthesisProblem:
    kwargs = {}
    for key, value in table.items():
        kwargs[key] = _problem_value(ctx, key, value)
    try:
        problem = SynthesisProblem(**kwargs)
    except InputError as exc:
        raise ctx.error("synthesis", _blame_problem(kwargs), str(exc)) from None
    if any(not np.isscalar(kwargs.get(k, 1.0)) for k in ("state_weight", "input_weight")):
        try:
            weight_matrices(plant, problem)
        except InputError as exc:
            key = "input_weight" if str(exc).startswith("input_weight") else "state_weight"
            raise ctx.error("synthesis", key, str(exc)) from None
    if problem.method != "lqr" and problem.locality is None and not plant.is_connected():
        try:
            plant.require_connected("synthesis without a locality bound (locality = \"none\")")
        except InputError as exc:
            raise ctx.error("synthesis", "locality", f"{exc}; or set locality to a number of hops") from None
    return problem


def _blame_problem(kwargs: dict) -> str:
    """The first key that SynthesisProblem rejects on its own (the constructor checks key by key)."""
    for key, value in kwargs.items():
        try:
            SynthesisProblem(**{key: value})
        except InputError:
            return key
    return next(iter(kwargs), "method")


def _problem_value(ctx: _Context, key: str, value):
    """Type-check one [synthesis] value and convert TOML spellings ("none", "inf", lists) to Python."""
    for item in (value if isinstance(value, (list, tuple)) else [value]):
        for v in (item if isinstance(item, (list, tuple)) else [item]):
            if not isinstance(v, bool):
                _within_64_bits(ctx, "synthesis", key, v)
    if key in ("method", "solver"):
        if not isinstance(value, str):
            raise ctx.error("synthesis", key, f"{key} must be a string, got {_show(value)}")
        return value.strip().lower()
    if key in ("horizon", "act_delay", "n_jobs"):
        _integer(ctx, "synthesis", key, value)
        return int(value)
    if key == "locality":
        if isinstance(value, str) and value.strip().lower() in ("none", "inf", "infinite"):
            return None
        if isinstance(value, float) and math.isinf(value) and value > 0:
            return None
        if isinstance(value, str) or isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            hint = f"; write {int(value)}" if isinstance(value, float) and value.is_integer() else ""
            raise ctx.error("synthesis", key, f"locality must be an integer number of hops or \"none\", "
                                              f"got {_show(value)}{hint}")
        return int(value)
    if key == "comm_speed":
        if isinstance(value, str) and value.strip().lower() in ("inf", "none", "infinite"):
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ctx.error("synthesis", key, f"comm_speed must be a number of hops per step or \"inf\", "
                                              f"got {_show(value)}")
        return None if math.isinf(value) and value > 0 else value
    if key in ("fir", "causal", "quiet"):
        if not isinstance(value, (bool, np.bool_)):
            raise ctx.error("synthesis", key, f"{key} must be true or false, got {_show(value)}")
        return bool(value)
    if key == "lqr_reference":
        if isinstance(value, str) and value.strip().lower() == "auto":
            return None
        if not isinstance(value, (bool, np.bool_)):
            raise ctx.error("synthesis", key, f"lqr_reference must be true, false or \"auto\", got {_show(value)}")
        return bool(value)
    if key == "scheduler":
        if not isinstance(value, str):
            raise ctx.error("synthesis", key, f"scheduler must be a Dask address string such as "
                                              f"\"tcp://127.0.0.1:8786\", got {_show(value)}")
        return value
    if key in ("state_weight", "input_weight"):
        return _weight_value(ctx, key, value)
    raise ctx.error("synthesis", key, f"unknown key '{key}'")  # pragma: no cover - filtered earlier


def _weight_value(ctx: _Context, key: str, value):
    if isinstance(value, bool):
        raise ctx.error("synthesis", key, f"{key} must be a number, a list (the diagonal) or a list of rows, "
                                          f"got {_show(value)}")
    if isinstance(value, (int, float, np.integer, np.floating)):
        return float(value)
    if isinstance(value, np.ndarray) or (hasattr(value, "toarray") and hasattr(value, "shape")):
        return value
    if isinstance(value, (list, tuple)):
        flat = [v for row in value for v in (row if isinstance(row, (list, tuple)) else [row])]
        if not value or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in flat):
            raise ctx.error("synthesis", key, f"{key} must be a number, a list of numbers (the diagonal) or a "
                                              f"list of equal-length rows of numbers, got {_show(value)}")
        nested = [isinstance(row, (list, tuple)) for row in value]
        if any(nested) and not all(nested):
            raise ctx.error("synthesis", key, f"{key} mixes numbers and rows; give a diagonal list or a matrix")
        if all(nested) and len({len(row) for row in value}) != 1:
            raise ctx.error("synthesis", key, f"{key} has rows of different lengths; a matrix needs equal rows")
        arr = np.asarray(value, dtype=float)
        return np.diag(arr) if arr.ndim == 1 else arr
    raise ctx.error("synthesis", key, f"{key} must be a number, a list (the diagonal) or a list of rows, "
                                      f"got {_show(value)}")


def _compile_tol(table: dict, ctx: _Context) -> float:
    if "tol" not in table:
        return DEFAULT_COMPILE_TOL
    tol = table["tol"]
    _number(ctx, "compile", "tol", tol)
    if not (math.isfinite(tol) and 0 <= tol < 1):
        raise ctx.error("compile", "tol", f"tol must be a number in [0, 1) (relative to the largest gain), "
                                          f"got {tol!r}")
    return float(tol)


# ---------------------------------------------------------------- small checks

# TOML integers are 64-bit; tomllib still hands over larger ones, which overflow any float conversion
_INT_LIMIT = 2**63


def _integer(ctx: _Context, table: str, key: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        hint = f"; write {int(value)}" if isinstance(value, float) and value.is_integer() else ""
        raise ctx.error(table, key, f"{key} must be an integer, got {_show(value)}{hint}")
    _within_64_bits(ctx, table, key, value)


def _within_64_bits(ctx: _Context, table: str, key: str, value) -> None:
    if isinstance(value, (int, np.integer)) and not -_INT_LIMIT <= int(value) < _INT_LIMIT:
        raise ctx.error(table, key, f"{key} = {_show(value)} is beyond the 64-bit integers TOML allows; "
                                    f"use a sensible size")


def _number(ctx: _Context, table: str, key: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ctx.error(table, key, f"{key} must be a number, got {_show(value)}")
    _within_64_bits(ctx, table, key, value)


def _actuated_type(ctx: _Context, value) -> None:
    if isinstance(value, str):
        return
    if isinstance(value, (list, tuple, np.ndarray)) and all(
            not isinstance(v, bool) and isinstance(v, (int, np.integer)) for v in value):
        return
    raise ctx.error("plant", "actuated", f"actuated must be \"all\", \"even\", \"odd\" or a list of 0-based node "
                                         f"indices such as [0, 2, 4], got {_show(value)}")


def _size_guard(ctx: _Context, key: str, count: int, what: str) -> None:
    if count > MAX_NODES:
        raise ctx.error("plant", key, f"{what} is more than the {MAX_NODES:,} nodes a spec may ask for; "
                                      f"synthesis and the compiled graph grow with the node count, so split the "
                                      f"network or use a smaller one")


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _close_match(key: str, known) -> str:
    import difflib

    match = difflib.get_close_matches(key, list(known), n=1)
    return f" (did you mean '{match[0]}'?)" if match else ""


# ---------------------------------------------------------------- locating keys in the text

_BARE = r"[A-Za-z0-9_-]+"
_QUOTED = r"\"(?:[^\"\\]|\\.)*\"|'[^']*'"
_KEY_PART = rf"(?:{_BARE}|{_QUOTED})"
_DOTTED = rf"{_KEY_PART}(?:\s*\.\s*{_KEY_PART})*"
_HEADER_RE = re.compile(rf"^\s*\[\[?\s*({_DOTTED})\s*\]\]?\s*(#.*)?$")
_KEY_RE = re.compile(rf"^\s*({_DOTTED})\s*=")


def _split_dotted(dotted: str) -> list[str]:
    parts = re.findall(rf"{_BARE}|{_QUOTED}", dotted)
    return [p[1:-1] if p[:1] in "\"'" else p for p in parts]


class _Locator:
    """Line numbers (1-based) of table headers and `key =` lines, found by scanning the text.

    Lines inside a multi-line array (e.g. an edge list) are skipped, so `[0, 1]` is not a header."""

    def __init__(self, text: str):
        self.lines = text.splitlines()
        self.keys: dict[tuple[str, str], int] = {}
        self.headers: dict[str, int] = {}
        self.by_line: dict[int, str] = {}
        table = ""
        depth = 0
        for number, line in enumerate(self.lines, start=1):
            code = _strip_comment(line)
            if depth > 0:
                depth = max(0, depth + _bracket_balance(code))
                continue
            header = _HEADER_RE.match(line)
            if header and "=" not in code:
                table = ".".join(_split_dotted(header.group(1)))
                self.headers.setdefault(table, number)
                continue
            match = _KEY_RE.match(code)
            if match:
                parts = _split_dotted(match.group(1))
                full = ".".join([table] + parts if table else parts)
                owner, _, key = full.rpartition(".")
                self.keys.setdefault((owner, key), number)
                self.by_line[number] = full
                depth = max(0, _bracket_balance(code[match.end():]))

    def key_line(self, table: str, key: str) -> int | None:
        return self.keys.get((table, key))

    def table_line(self, table: str) -> int | None:
        return self.headers.get(table)

    def key_on_line(self, number: int) -> str | None:
        """The dotted key written on line `number`, qualified by its table (for syntax errors)."""
        return self.by_line.get(number)


def _strip_comment(line: str) -> str:
    out, quote = [], None
    for ch in line:
        if quote:
            out.append(ch)
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
            out.append(ch)
        elif ch == "#":
            break
        else:
            out.append(ch)
    return "".join(out)


def _bracket_balance(code: str) -> int:
    balance, quote = 0, None
    for ch in code:
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            balance += 1
        elif ch in "]}":
            balance -= 1
    return balance


_AT_LINE = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_AT_END = re.compile(r"\s*\(at end of document\)\s*$")


def _syntax_error(exc: tomllib.TOMLDecodeError, text: str, locator: _Locator, source: str) -> SpecError:
    message = str(exc)
    line = column = None
    found = _AT_LINE.search(message)
    if found:
        line, column = int(found.group(1)), int(found.group(2))
        message = message[:found.start()]
    elif _AT_END.search(message):
        message = message[:_AT_END.search(message).start()]
        nonblank = [i for i, l in enumerate(locator.lines, start=1) if _strip_comment(l).strip()]
        line = nonblank[-1] if nonblank else None
    key = locator.key_on_line(line) if line is not None else None
    where = f", column {column}" if column is not None else ""
    hint = ("; strings need quotes (method = \"sls\"), booleans are true/false, lists use [ ]"
            if "Invalid value" in message else "")
    return SpecError(f"TOML syntax error in {source}{where}: {message}{hint}", key=key, line=line)
