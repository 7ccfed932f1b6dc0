"""The graph IR (blocks, ports, edges), its executors and its exporters."""

from mesocircuit.graph.execute import LoweredGraph, Trace, lower, simulate, simulate_batch
from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, Role, SignalGraph
from mesocircuit.graph.meta import PlantInfo, Provenance

__all__ = ["BlockKind", "EdgeClass", "GraphBuilder", "Role", "SignalGraph", "PlantInfo", "Provenance", "LoweredGraph",
           "Trace", "lower", "simulate", "simulate_batch"]
