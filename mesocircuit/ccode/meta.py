"""The one place the C backend reads a graph's metadata (graph.plant: sizes, the state/actuator ->
node maps, A and B; graph.provenance: the horizon). Everything else the backend needs comes from the
stable block and edge arrays of the IR (kind/node/role/value/index/source/k/lag; src/src_port/dst/
dst_port/sign), so an IR refactor of the metadata touches this file only (docs/ARCHITECTURE.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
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


def plant_facts(graph: SignalGraph) -> PlantFacts:
    """Sizes, node maps and plant matrices of a compiled graph (graph.plant: PlantInfo, checked once
    when the graph was built; graph.provenance for the horizon)."""
    if not isinstance(graph, SignalGraph):
        raise InputError(f"codegen needs a SignalGraph or a CompiledController, got {type(graph).__name__}")
    plant = graph.plant
    missing = [k for k in ("A", "B", "state_node", "actuator_node") if getattr(plant, k) is None]
    if missing:
        raise InputError(f"the graph carries no {', '.join(missing)}; the C harness simulates the plant "
                         f"x(t+1) = A x + B u + w and places states and actuators at nodes: compile the graph "
                         f"from synthesized maps (compile_maps) or give its PlantInfo these fields")
    A = sp.csr_array(plant.A, dtype=float)
    B = sp.csr_array(plant.B, dtype=float)
    A.sort_indices()
    B.sort_indices()
    state_node = np.asarray(plant.state_node, dtype=np.int64)
    actuator_node = np.asarray(plant.actuator_node, dtype=np.int64)
    n_nodes = max(int(plant.n_nodes), int(graph.node.max(initial=-1)) + 1)
    prov = graph.provenance
    return PlantFacts(n_states=int(plant.n_states), n_inputs=int(plant.n_inputs), n_nodes=n_nodes,
                      state_node=state_node, actuator_node=actuator_node, A=A, B=B,
                      horizon=None if prov.horizon is None else int(prov.horizon),
                      method=None if prov.method is None else str(prov.method))
