"""Analysis passes over the graph IR: edge classes, pathway counts, memory, causality, realization,
equations, numerical health, and the bundled report. Each pass is a plain function graph -> frozen dataclass."""

from mesocircuit.analysis.causality import (AlgebraicLoop, CausalityReport, LagMismatch, UnavailableRead,
                                            check_causality)
from mesocircuit.analysis.classify import ClassificationMismatch, EdgeClassification, classify_edges
from mesocircuit.analysis.health import numerical_health
from mesocircuit.analysis.equations import NodeEquations, controller_equations, symbolic_transfer_check
from mesocircuit.analysis.memory import MemoryPatch, MemoryReport, memory, memory_patch
from mesocircuit.analysis.pathways import PATHWAYS, PathwayCounts, count_pathways
from mesocircuit.analysis.realization import RealizationReport, check_realization
from mesocircuit.analysis.report import AnalysisReport, analyze
from mesocircuit.analysis import iop_report, outfb_report  # noqa: F401,E402 - register their circuits' report hooks

__all__ = [
    "AlgebraicLoop", "AnalysisReport", "CausalityReport", "ClassificationMismatch", "EdgeClassification",
    "LagMismatch", "MemoryPatch", "MemoryReport", "NodeEquations", "PATHWAYS", "PathwayCounts",
    "RealizationReport", "UnavailableRead", "analyze", "check_causality", "check_realization",
    "classify_edges", "controller_equations", "count_pathways", "memory", "memory_patch",
    "numerical_health", "symbolic_transfer_check",
]

