"""The paper's figures drawn from this program's own results: impulse responses of LQR, M-Design and
SLS (simulated on the compiled graphs), the sparsity of M(1) and R(2), one node's memory patch, and
the IFP / forward-path counts over actuator density. `figure_data` computes what the figures show,
`write_figures` draws them (PNG and SVG, written atomically) and returns the data with the paths.

Indices are 0-based here as everywhere in the program, and every axis that names a node says so.
"""

from mesocircuit.figures.data import (FIGURE_MAX_NODES, METHOD_TITLES, METHODS, RATIO_BASE_LOCALITY,  # noqa: F401
                                      RATIO_MAX_HORIZON, RATIO_SPACINGS, RATIO_SPECTRAL_RADIUS, FigureData,
                                      FigureSet, ImpulseResponse, RatioPoint, SparsityPattern, figure_data)
from mesocircuit.figures.draw import (PATHWAY_COLORS, PATHWAY_LABELS, draw_impulse, draw_memory_patch,  # noqa: F401
                                      draw_ratio, draw_sparsity, write_figures)

__all__ = ["FigureSet", "FigureData", "ImpulseResponse", "SparsityPattern", "RatioPoint", "figure_data",
           "write_figures", "draw_impulse", "draw_sparsity", "draw_memory_patch", "draw_ratio", "METHODS",
           "METHOD_TITLES", "FIGURE_MAX_NODES", "PATHWAY_LABELS", "PATHWAY_COLORS"]
