"""The graph IR (blocks, ports, edges), its executors and its exporters."""

from mesocircuit.graph.ir import BlockKind, EdgeClass, GraphBuilder, Role, SignalGraph

__all__ = ["BlockKind", "EdgeClass", "GraphBuilder", "Role", "SignalGraph"]
