"""The paper's figures drawn from this program's own results: impulse responses of LQR, M-Design and
SLS (simulated on the compiled graphs), the sparsity of M(1) and R(2), one node's memory patch, and
the IFP / forward-path counts over actuator density. `figures.data` holds what the figures show and
`figures.draw` draws it; `mesocircuit.experiments.paper_figures` computes the data (`figure_data`) and
writes the figures (`write_figures`, PNG and SVG, written atomically).

Indices are 0-based here as everywhere in the program, and every axis that names a node says so.
"""

from mesocircuit.figures.data import (FIGURE_MAX_NODES, FigureData, FigureSet, ImpulseResponse, RatioPoint,
                                      SparsityPattern)
from mesocircuit.figures.draw import (PATHWAY_COLORS, PATHWAY_LABELS, draw_impulse, draw_memory_patch, draw_ratio,
                                      draw_sparsity)

__all__ = ["FigureSet", "FigureData", "ImpulseResponse", "SparsityPattern", "RatioPoint", "draw_impulse",
           "draw_sparsity", "draw_memory_patch", "draw_ratio", "FIGURE_MAX_NODES",
           "PATHWAY_LABELS", "PATHWAY_COLORS"]
