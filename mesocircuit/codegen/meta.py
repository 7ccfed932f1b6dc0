"""The one place the C backend reads a graph's metadata: sizes, the state/actuator -> node maps, the
plant matrices A and B, and the horizon. Everything else the backend needs comes from the stable
block and edge arrays of the IR (kind/node/role/value/index/source/k/lag; src/src_port/dst/dst_port/
sign), so an IR refactor of the metadata touches this file only."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.errors import InputError
from mesocircuit.graph.ir import SignalGraph

__all__ = ["PlantFacts", "plant_facts"]


@dataclass(frozen=True, eq=False)
class PlantFacts:
    """What the generated harness needs to know about the plant and the network."""

    n_states: int
    n_inputs: int
    n_nodes: int
    state_node: np.ndarray      # (n_states,) node of each state
    actuator_node: np.ndarray   # (n_inputs,) node of each actuator
    A: sp.csr_array
    B: sp.csr_array
    horizon: int | None
    method: str | None


def _get(meta, key, default=None):
    # typed metadata (attributes) or the older string-keyed mapping: read either
    if hasattr(meta, key) and not isinstance(meta, dict) and not hasattr(meta, "keys"):
        return getattr(meta, key)
    try:
        return meta[key] if key in meta else default
    except TypeError:
        return getattr(meta, key, default)


def plant_facts(graph: SignalGraph) -> PlantFacts:
    """Sizes, node maps and plant matrices of a compiled graph, checked against each other."""
    if not isinstance(graph, SignalGraph):
        raise InputError(f"codegen needs a SignalGraph or a CompiledController, got {type(graph).__name__}")
    meta = graph.meta
    A, B = _get(meta, "A"), _get(meta, "B")
    state_node, actuator_node = _get(meta, "state_node"), _get(meta, "actuator_node")
    missing = [k for k, v in (("A", A), ("B", B), ("state_node", state_node), ("actuator_node", actuator_node))
               if v is None]
    if missing:
        raise InputError(f"the graph carries no {', '.join(missing)}; the C harness simulates the plant "
                         f"x(t+1) = A x + B u + w and places states and actuators at nodes: compile the graph "
                         f"from synthesized maps (compile_maps) or give it this metadata")
    A = sp.csr_array(A, dtype=float)
    B = sp.csr_array(B, dtype=float)
    n, m = int(A.shape[0]), int(B.shape[1])
    state_node = np.asarray(state_node, dtype=np.int64).ravel()
    actuator_node = np.asarray(actuator_node, dtype=np.int64).ravel()
    if A.shape != (n, n) or B.shape[0] != n or state_node.size != n or actuator_node.size != m:
        raise InputError(f"plant metadata disagrees with itself: A is {A.shape}, B is {B.shape}, "
                         f"{state_node.size} state nodes, {actuator_node.size} actuator nodes")
    n_nodes = int(_get(meta, "n_nodes", 0) or 0)
    n_nodes = max(n_nodes, int(state_node.max(initial=-1)) + 1, int(actuator_node.max(initial=-1)) + 1,
                  int(graph.node.max(initial=-1)) + 1)
    for label, arr in (("state_node", state_node), ("actuator_node", actuator_node)):
        if arr.size and arr.min() < 0:
            raise InputError(f"{label} has a negative node index {int(arr.min())}")
    A.sort_indices()
    B.sort_indices()
    horizon = _get(meta, "horizon")
    method = _get(meta, "method")
    return PlantFacts(n_states=n, n_inputs=m, n_nodes=n_nodes, state_node=state_node,
                      actuator_node=actuator_node, A=A, B=B,
                      horizon=None if horizon is None else int(horizon),
                      method=None if method is None else str(method))
