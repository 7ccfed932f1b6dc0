"""Typed, frozen metadata a SignalGraph carries: the plant it closes the loop with (`PlantInfo`:
sizes, node maps, A and B) and how it was made (`Provenance`: method, horizon, constraints,
tolerance and what the tolerance cost). The closed-loop maps are *not* here: they travel beside the
graph (CompiledController.maps) and the passes that need them take `maps` as an argument.

A field that is None is unavailable (a hand-built graph, or a file that did not record it); readers
report it as unavailable, never as 0 or False.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import GraphError
from mesocircuit.core.methods import LOCALITY_GRAPHS, METHODS, REALIZATIONS, Method, realization_known

__all__ = ["PlantInfo", "Provenance", "METHODS", "MAX_STEPS"]

_INDEX_LIMIT = 2**31 - 1   # block ids, node and state indices are int32 in the IR
# the most steps any step count of a graph may hold (horizon, delays, latencies, k, lag): k and lag are
# int16 in the IR, so no compiled graph holds more (the compiler's MAX_HORIZON is this)
MAX_STEPS = int(np.iinfo(np.int16).max)


def _short(value) -> str:
    """A value for a message: a huge integer from a file is not echoed digit by digit."""
    if isinstance(value, int) and abs(value) >= 10**30:
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= 80 else text[:80] + "..."


def _count(name: str, value) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or \
            not 0 <= value <= _INDEX_LIMIT:
        raise GraphError(f"plant.{name} must be a whole number in 0..{_INDEX_LIMIT}, got {value!r}", key=name)
    return int(value)


def _frozen_array(arr) -> np.ndarray:
    arr = np.array(arr, dtype=np.int64, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class PlantInfo:
    """The plant a graph closes the loop with: `n_states`, `n_inputs`, `n_nodes` (always known),
    `state_node[i]` / `actuator_node[p]` (the network node of state i / actuator p; read-only
    int64 arrays) and the matrices `A` (n_states x n_states) and `B` (n_states x n_inputs) as CSR
    arrays. The node maps and matrices are None where unknown; the executors need A and B."""

    n_states: int
    n_inputs: int
    n_nodes: int
    state_node: np.ndarray | None = None
    actuator_node: np.ndarray | None = None
    A: sp.csr_array | None = None
    B: sp.csr_array | None = None
    node_labels: tuple | None = None   # the user's names of the nodes (edge files, node_labels); None: 0..n-1

    def __post_init__(self):
        # normalizing the fields while the object is being made; nothing writes them afterwards
        put = object.__setattr__
        n, m, nodes = (_count(k, getattr(self, k)) for k in ("n_states", "n_inputs", "n_nodes"))
        put(self, "n_states", n)
        put(self, "n_inputs", m)
        put(self, "n_nodes", nodes)
        for key, length, what in (("state_node", n, "n_states"), ("actuator_node", m, "n_inputs")):
            val = getattr(self, key)
            if val is None:
                continue
            arr = np.asarray(val)
            if arr.ndim != 1 or arr.size != length or (arr.size and arr.dtype.kind not in "iu"):
                raise GraphError(f"plant.{key} must hold {length} whole numbers (one per {what[2:]}), "
                                 f"got shape {arr.shape}", key=key)
            if arr.size and (arr.min() < 0 or arr.max() >= nodes):
                raise GraphError(f"plant.{key} names a node outside 0..{nodes - 1} (plant.n_nodes is {nodes})", key=key)
            put(self, key, _frozen_array(arr))
        if self.node_labels is not None:
            labels = tuple(str(label) for label in self.node_labels)
            if len(labels) != nodes:
                raise GraphError(f"plant.node_labels must hold {nodes} names (one per node), got {len(labels)}",
                                 key="node_labels")
            put(self, "node_labels", labels)
        for key, shape in (("A", (n, n)), ("B", (n, m))):
            val = getattr(self, key)
            if val is None:
                continue
            mat = sp.csr_array(val, dtype=np.float64)
            if tuple(mat.shape) != shape:
                raise GraphError(f"plant.{key} has shape {list(mat.shape)}, but n_states / n_inputs say "
                                 f"{list(shape)}", key=key)
            if not np.all(np.isfinite(mat.data)):
                raise GraphError(f"plant.{key} contains NaN or inf", key=key)
            put(self, key, mat)

    @property
    def has_matrices(self) -> bool:
        return self.A is not None and self.B is not None

    def node_of_state(self, state: int) -> int:
        """Network node of `state`; -1 for no state (source -1) or when the map is unknown."""
        if state < 0 or self.state_node is None:
            return -1
        return int(self.state_node[state])


@dataclass(frozen=True)
class Provenance:
    """How the graph was made. `method` (one of METHODS), `horizon` T, `fir`, the constraints
    `locality` d, `comm_speed` c, `act_delay` a and `sense_delay` s (as the SynthesisProblem had
    them: locality None means no locality, comm_speed None instantaneous), the compile tolerance `tol`, and what it
    cost: `gains_dropped` and `realization_error`. Every field is None when unknown; a graph with
    `method` None was not made by compile_maps (hand-built, or read from a file without it)."""

    method: str | None = None
    horizon: int | None = None
    fir: bool | None = None
    locality: int | None = None
    comm_speed: float | None = None
    act_delay: int | None = None
    sense_delay: int | None = None
    tol: float | None = None
    gains_dropped: int | None = None
    realization_error: float | None = None
    realization: str | None = None    # None: the method's default (patch for SLS); mesocircuit.core.methods
    locality_graph: str | None = None  # None: "undirected" (hops on the topology); "directed": along A's couplings

    def __post_init__(self):
        if self.method is not None and self.method not in METHODS:
            raise GraphError(f"provenance.method is {self.method!r}; it must be one of {', '.join(METHODS)}", key="method")
        if self.method is not None:   # the type, whether it came from a synthesis or from a file's string
            object.__setattr__(self, "method", Method(self.method))
        for key in ("horizon", "locality", "act_delay", "sense_delay", "gains_dropped"):
            val = getattr(self, key)
            if val is not None and (isinstance(val, (bool, np.bool_)) or not isinstance(val, (int, np.integer))
                                    or not 0 <= val <= _INDEX_LIMIT):
                raise GraphError(f"provenance.{key} must be a whole number in 0..{_INDEX_LIMIT} or None, got "
                                 f"{_short(val)}", key=key)
        # step counts bounded before any arithmetic reads them: T <= MAX_STEPS, a and s <= T (as a problem has them)
        if self.horizon is not None and self.horizon > MAX_STEPS:
            raise GraphError(f"provenance.horizon is {self.horizon}, more than the {MAX_STEPS} steps a graph can "
                             f"hold; re-export the graph with 'mesocircuit compile ... --graph-json'", key="horizon")
        limit = MAX_STEPS if self.horizon is None else self.horizon
        for key in ("act_delay", "sense_delay"):
            val = getattr(self, key)
            if val is not None and val > limit:
                raise GraphError(f"provenance.{key} is {val}, beyond the horizon {limit} (a delay is at most the "
                                 f"horizon T); re-export the graph with 'mesocircuit compile ... --graph-json'",
                                 key=key)
        if self.realization is not None and not realization_known(self.realization):
            raise GraphError(f"provenance.realization is {self.realization!r}; it must be one of "
                             f"{', '.join(REALIZATIONS)} or an installed plugin's", key="realization")
        if self.locality_graph is not None and self.locality_graph not in LOCALITY_GRAPHS:
            raise GraphError(f"provenance.locality_graph is {self.locality_graph!r}; it must be one of "
                             f"{', '.join(LOCALITY_GRAPHS)}", key="locality_graph")
        if self.fir is not None and not isinstance(self.fir, (bool, np.bool_)):
            raise GraphError(f"provenance.fir must be true, false or None, got {self.fir!r}", key="fir")
        for key in ("comm_speed", "tol", "realization_error"):
            val = getattr(self, key)
            if val is not None and (isinstance(val, (bool, np.bool_)) or not isinstance(val, (int, float, np.integer,
                                                                                             np.floating))):
                raise GraphError(f"provenance.{key} must be a number or None, got {val!r}", key=key)
        if self.comm_speed is not None and not (math.isfinite(self.comm_speed) and self.comm_speed > 0):
            raise GraphError(f"provenance.comm_speed must be a finite number > 0 or None, got {self.comm_speed!r}", key="comm_speed")
        if self.tol is not None and not (math.isfinite(self.tol) and 0 <= self.tol < 1):
            raise GraphError(f"provenance.tol must be a number in [0, 1), got {self.tol!r}", key="tol")

    @property
    def known(self) -> bool:
        """Was the graph made by compile_maps (is the method recorded)?"""
        return self.method is not None
