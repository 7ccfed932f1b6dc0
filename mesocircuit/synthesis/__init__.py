"""Synthesis: plant + problem -> ClosedLoopMaps (R, M or K; supports; costs)."""

from mesocircuit.synthesis.families import chain, from_graph, grid, ring
from mesocircuit.synthesis.hops import hop_table
from mesocircuit.synthesis.maps import ClosedLoopMaps
from mesocircuit.synthesis.plant import Plant, parse_actuated
from mesocircuit.synthesis.problem import RunSettings, SynthesisProblem, comm_latency, support_radius
from mesocircuit.synthesis.solve import synthesize

__all__ = ["ClosedLoopMaps", "Plant", "SynthesisProblem", "RunSettings", "synthesize", "ring", "chain", "grid",
           "from_graph", "hop_table", "parse_actuated", "comm_latency", "support_radius"]
