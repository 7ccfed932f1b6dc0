"""The signal-flow graph IR: typed blocks with ports, edges (source port -> destination port),
built by a GraphBuilder and frozen into a SignalGraph (validated once, immutable afterwards). Only
GraphBuilder.build() makes a SignalGraph: calling the class, or dataclasses.replace on a graph, is
refused; a changed copy goes through the builder (graph.rebuilt(...), or graph.thaw() then build()).

Storage is structure-of-arrays (NumPy), so 10^4 nodes x T = 20 (millions of edges) fit in a few GB.

Per-step semantics (what both executors implement):
  PLANT        outputs x_i(t) on port i and w_i(t) on port n_states + i; input port p carries u_p(t);
               at the end of the step x(t+1) = A x(t) + B u(t) + w(t). No direct feedthrough.
  SENSOR       out = in (wired from a plant x port)        DIST_SENSOR  out = in (from a plant w port)
  SUMMER       out = sum_e sign_e * in_e (one input port per incoming edge)
  GAIN         out = value * in
  DELAY        out(t) = in(t - 1), initially 0 (a unit delay z^-1)
  LINK         out(t) = in(t - latency); latency 0 is a wire (direct feedthrough)
  SENSE        out(t) = in(t - s) at the sensor's own node (the sensing delay; part of sensing, no link)
  ACTUATOR     out = in, wired to the plant input port of its actuator
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesocircuit.core.display import one_line
from mesocircuit.core.errors import GraphError
from mesocircuit.graph.kinds import GAIN_LETTER, BlockKind, EdgeClass, Role, check_codes, kind_is, per_kind, spec_of
from mesocircuit.graph.meta import PlantInfo, Provenance

__all__ = ["BlockKind", "Role", "EdgeClass", "SignalGraph", "GraphBuilder", "PlantInfo", "Provenance", "GAIN_LETTER",
           "BLOCK_DTYPES", "EDGE_DTYPES"]


_BLOCK_FIELDS = ("kind", "node", "role", "value", "index", "source", "k", "lag")
_EDGE_FIELDS = ("src", "src_port", "dst", "dst_port", "sign", "intent")
# the NumPy dtype of each block and edge column of a SignalGraph (the builder casts to these, graph files are read as them)
BLOCK_DTYPES = dict(kind=np.int8, node=np.int32, role=np.int8, value=np.float64, index=np.int32,
                    source=np.int32, k=np.int16, lag=np.int16)
EDGE_DTYPES = dict(src=np.int32, src_port=np.int32, dst=np.int32, dst_port=np.int32, sign=np.int8,
                   intent=np.int8)


@dataclass(frozen=True, eq=False, init=False)
class SignalGraph:
    """A frozen signal-flow graph. Block i has `kind[i]`, network `node[i]` (-1 for the plant),
    compiler `role[i]`, `value[i]` (gain value; latency for links), `index[i]` (state index for a
    sensor and for delta-hat / x-hat summers, actuator index for an actuator and its summer, the
    state or actuator row of a gain), `source[i]` (the state whose signal - delta-hat, w or x - a
    gain / delay / link carries; its node is plant.state_node[source]), `k[i]` (spectral index of a
    gain) and `lag[i]` (the lag a gain reads, or a delay cell holds). Edge e runs from output port
    `src_port[e]` of block `src[e]` to input port `dst_port[e]` of block `dst[e]`, with `sign[e]`
    (+1/-1, used by summers) and `intent[e]` (the EdgeClass the compiler meant).

    `plant` (PlantInfo: sizes, node maps, A, B) and `provenance` (Provenance: method, horizon,
    constraints, tolerance) are typed and frozen (graph/meta.py); the closed-loop maps are not part
    of the graph (CompiledController.maps carries them beside it).

    Only GraphBuilder.build() makes one (so every graph has passed graph/validate.py once, and its
    provenance is the one given to build()); `rebuilt(...)` is the way to a changed copy."""

    kind: np.ndarray
    node: np.ndarray
    role: np.ndarray
    value: np.ndarray
    index: np.ndarray
    source: np.ndarray
    k: np.ndarray
    lag: np.ndarray
    src: np.ndarray
    src_port: np.ndarray
    dst: np.ndarray
    dst_port: np.ndarray
    sign: np.ndarray
    intent: np.ndarray
    plant: PlantInfo
    provenance: Provenance = Provenance()

    def __init__(self, *args, **kwargs):
        raise GraphError("a SignalGraph is made only by GraphBuilder.build(), which validates it: build one with "
                         "GraphBuilder(plant) ... build(provenance=...), or change a graph with "
                         "graph.rebuilt(value=..., provenance=...) (dataclasses.replace is refused too)")

    @classmethod
    def _sealed(cls, columns: dict, plant: PlantInfo, provenance: Provenance) -> "SignalGraph":
        """The frozen graph of checked, read-only columns (GraphBuilder.build() is the only caller)."""
        graph = object.__new__(cls)
        for name, val in {**columns, "plant": plant, "provenance": provenance}.items():
            object.__setattr__(graph, name, val)
        return graph

    def __repr__(self) -> str:
        """A SignalGraph in one line: its sizes and provenance, never its arrays."""
        horizon = getattr(self.provenance, "horizon", None)
        return one_line("SignalGraph", [
            str(self.method or "?"), f"{self.n_nodes} nodes", f"{self.n_states} states", f"{self.n_inputs} actuators",
            f"{self.n_blocks} blocks", f"{self.n_edges} edges", None if horizon is None else f"T={horizon}"])

    def rebuilt(self, *, plant: PlantInfo | None = None, provenance: Provenance | None = None,
                **columns) -> "SignalGraph":
        """A new graph, validated by the builder: this one with the given block / edge columns (same
        length, e.g. value=..., intent=...), plant or provenance in place of its own."""
        unknown = sorted(set(columns) - set(_BLOCK_FIELDS + _EDGE_FIELDS))
        if unknown:
            raise GraphError(f"rebuilt: {unknown[0]!r} is not a block or edge column (columns: "
                             f"{', '.join(_BLOCK_FIELDS + _EDGE_FIELDS)})")
        builder = GraphBuilder(self.plant if plant is None else plant)
        builder.add_blocks(**{f: np.array(columns.get(f, getattr(self, f))) for f in _BLOCK_FIELDS})
        builder.connect_many(**{f: np.array(columns.get(f, getattr(self, f))) for f in _EDGE_FIELDS})
        return builder.build(self.provenance if provenance is None else provenance)

    @property
    def n_blocks(self) -> int:
        return int(self.kind.size)

    @property
    def n_edges(self) -> int:
        return int(self.src.size)

    @property
    def plant_block(self) -> int | None:
        hits = np.flatnonzero(kind_is(self.kind, "part", "plant"))
        return int(hits[0]) if hits.size else None

    @property
    def n_states(self) -> int:
        return self.plant.n_states

    @property
    def n_inputs(self) -> int:
        return self.plant.n_inputs

    @property
    def n_nodes(self) -> int:
        return self.plant.n_nodes

    @property
    def method(self) -> str | None:
        """The synthesis method the graph realizes (None when unknown)."""
        return self.provenance.method

    def blocks_of(self, kind: BlockKind, role: Role | None = None) -> np.ndarray:
        mask = self.kind == kind
        if role is not None:
            mask &= self.role == role
        return np.flatnonzero(mask)

    def latency(self) -> np.ndarray:
        """Latency (steps) of each block, as its kind declares (graph/kinds.py): 1 for delays and
        the plant, `value` for links, 0 for feedthrough blocks."""
        return per_kind(self.kind, self.value, "latency", np.int64)

    def coefficient(self) -> np.ndarray:
        """Per block, the factor c of out = c * in (gains: their value; 1 for wires; unused by summers)."""
        return per_kind(self.kind, self.value, "coefficient", np.float64)

    def has_feedthrough(self) -> np.ndarray:
        """Per block: does its output at t depend on its input at t (latency 0)?"""
        return self.latency() == 0

    def block_name(self, b: int) -> str:
        """A readable, stable name (0-based node and state indices), as the block's kind declares it."""
        return spec_of(self.kind[int(b)]).name_of(self, int(b))

    def source_node_of(self, b: int) -> int:
        """Network node of the state whose signal block b carries (-1 if it carries none or the
        state -> node map is unknown)."""
        return self.plant.node_of_state(int(self.source[b]))

    def port_name(self, b: int, port: int, output: bool) -> str:
        if spec_of(self.kind[b]).inputs == "plant":
            n = self.n_states
            if output:
                return f"plant.{'x' if port < n else 'w'}{port if port < n else port - n}"
            return f"plant.u{port}"
        return f"{self.block_name(b)}.{'out' if output else f'in{port}'}"

    def nbytes(self) -> int:
        return int(sum(getattr(self, f).nbytes for f in _BLOCK_FIELDS + _EDGE_FIELDS))

    def thaw(self) -> "GraphBuilder":
        """A builder holding a copy of this graph, for edits (the graph itself stays frozen); its
        build() keeps this graph's provenance unless given another."""
        builder = GraphBuilder(self.plant, self.provenance)
        builder.add_blocks(**{f: getattr(self, f).copy() for f in _BLOCK_FIELDS})
        builder.connect_many(**{f: getattr(self, f).copy() for f in _EDGE_FIELDS})
        return builder


class GraphBuilder:
    """Collects blocks and edges (vectorized: whole arrays at a time), then `build()` validates and
    freezes them. Summer input ports are numbered at build time in the order edges were added.
    `plant` (PlantInfo) is required: every graph knows its sizes. The graph's provenance is the one
    given to build(provenance), else the one given here (read-only in between: nothing patches it)."""

    def __init__(self, plant: PlantInfo, provenance: Provenance | None = None):
        if not isinstance(plant, PlantInfo):
            raise GraphError(f"GraphBuilder needs a PlantInfo (sizes, node maps, A, B), got {type(plant).__name__}; "
                             f"e.g. GraphBuilder(PlantInfo(n_states=1, n_inputs=1, n_nodes=1))")
        self._blocks: dict[str, list[np.ndarray]] = {f: [] for f in _BLOCK_FIELDS}
        self._edges: dict[str, list[np.ndarray]] = {f: [] for f in _EDGE_FIELDS}
        self._n_blocks = 0
        self.plant = plant
        self._provenance = Provenance() if provenance is None else provenance
        self._built = False

    @property
    def provenance(self) -> Provenance:
        """The provenance build() gives the graph unless it is given another."""
        return self._provenance

    @property
    def n_blocks(self) -> int:
        return self._n_blocks

    @property
    def n_edges(self) -> int:
        return int(sum(a.size for a in self._edges["src"]))

    def add_blocks(self, kind, node, role=Role.NONE, value=0.0, index=-1, source=-1, k=-1,
                   lag=-1) -> np.ndarray:
        """Add len(kind) blocks (scalars broadcast); return their ids."""
        kind = np.atleast_1d(np.asarray(kind))
        count = kind.size
        values = dict(kind=kind, node=node, role=role, value=value, index=index, source=source,
                      k=k, lag=lag)
        for name, val in values.items():
            arr = np.broadcast_to(np.asarray(val), (count,)).astype(BLOCK_DTYPES[name], copy=True)
            self._blocks[name].append(arr)
        ids = np.arange(self._n_blocks, self._n_blocks + count, dtype=np.int64)
        self._n_blocks += count
        return ids

    def add_block(self, kind, node, **attrs) -> int:
        return int(self.add_blocks(kind, node, **attrs)[0])

    def connect_many(self, src, dst, src_port=0, dst_port=-1, sign=1, intent=EdgeClass.FORWARD) -> None:
        """Add edges src -> dst (arrays; scalars broadcast). dst_port -1 means 'next free summer port'."""
        src = np.atleast_1d(np.asarray(src))
        count = src.size
        values = dict(src=src, src_port=src_port, dst=dst, dst_port=dst_port, sign=sign, intent=intent)
        for name, val in values.items():
            arr = np.broadcast_to(np.asarray(val), (count,)).astype(EDGE_DTYPES[name], copy=True)
            self._edges[name].append(arr)

    def connect(self, src: int, dst: int, src_port: int = 0, dst_port: int = -1, sign: int = 1,
                intent: EdgeClass = EdgeClass.FORWARD) -> None:
        self.connect_many([src], [dst], src_port, dst_port, sign, intent)

    def build(self, provenance: Provenance | None = None) -> SignalGraph:
        """Validate once (graph/validate.py: wiring, ports, and blocks against the metadata) and freeze,
        with `provenance` (default: the one the builder was made with) as the graph's."""
        from mesocircuit.graph.validate import check_graph

        if self._built:
            raise GraphError("this builder was already built; call graph.thaw() for a new editable copy")
        provenance = self._provenance if provenance is None else provenance
        if not isinstance(provenance, Provenance):
            raise GraphError(f"build(provenance=...) needs a Provenance, got {type(provenance).__name__}")
        blocks = {f: _cat(self._blocks[f], BLOCK_DTYPES[f]) for f in _BLOCK_FIELDS}
        edges = {f: _cat(self._edges[f], EDGE_DTYPES[f]) for f in _EDGE_FIELDS}
        _number_summer_ports(blocks, edges)
        check_graph(blocks, edges, self.plant, provenance)
        for arr in list(blocks.values()) + list(edges.values()):
            arr.setflags(write=False)
        self._built = True
        return SignalGraph._sealed({**blocks, **edges}, self.plant, provenance)


def _cat(parts, dtype) -> np.ndarray:
    return np.concatenate(parts).astype(dtype, copy=False) if parts else np.zeros(0, dtype=dtype)


def _number_summer_ports(blocks, edges) -> None:
    kind = blocks["kind"]
    dst = edges["dst"].astype(np.int64)
    if dst.size == 0:
        return
    if dst.min() < 0 or dst.max() >= kind.size:
        bad = int(dst[(dst < 0) | (dst >= kind.size)][0])
        raise GraphError(f"an edge ends at block {bad}, but only blocks 0..{kind.size - 1} exist")
    check_codes(kind)   # an unregistered kind is refused before anything reads the table
    summed = kind_is(kind, "inputs", "summed")
    auto = (edges["dst_port"] < 0) & summed[dst]
    if np.any(auto):
        idx = np.flatnonzero(auto)
        order = idx[np.argsort(dst[idx], kind="stable")]
        d = dst[order]
        starts = np.r_[0, np.flatnonzero(np.diff(d)) + 1]
        rank = np.arange(d.size) - np.repeat(starts, np.diff(np.r_[starts, d.size]))
        # continue after any explicitly numbered ports of the same summer
        explicit = (~auto) & summed[dst]
        base = np.zeros(kind.size, dtype=np.int64)
        if np.any(explicit):
            np.maximum.at(base, dst[explicit], edges["dst_port"][explicit].astype(np.int64) + 1)
        edges["dst_port"][order] = (base[d] + rank).astype(np.int32)
    # single-input blocks have port 0; the plant's ports must be named (checked in validate)
    rest = (edges["dst_port"] < 0) & (~kind_is(kind[dst], "inputs", "plant"))
    edges["dst_port"][rest] = 0
