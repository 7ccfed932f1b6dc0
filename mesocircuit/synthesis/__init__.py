"""Synthesis: plant + problem -> ClosedLoopMaps (R, M or K; supports; costs)."""

from mesocircuit.synthesis.maps import ClosedLoopMaps
from mesocircuit.synthesis.plant import Plant, chain, from_graph, grid, hop_table, parse_actuated, ring
from mesocircuit.synthesis.problem import RunSettings, SynthesisProblem, comm_latency, support_radius
from mesocircuit.synthesis.solve import synthesize

__all__ = ["ClosedLoopMaps", "Plant", "SynthesisProblem", "RunSettings", "synthesize", "ring", "chain", "grid",
           "from_graph", "hop_table", "parse_actuated", "comm_latency", "support_radius"]
