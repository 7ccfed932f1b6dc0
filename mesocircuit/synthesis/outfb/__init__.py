"""Output-feedback SLS synthesis (conventions section 9): the public API for the layers above. Modules inside
synthesis import from the defining submodule (measurement, qp, kkt, maps, dense, dispatch, design, solve)."""

from mesocircuit.synthesis.outfb.dispatch import OUTFB_SOLVERS, feasible, solve_assembled
from mesocircuit.synthesis.outfb.kkt import KKTInfeasible, solve_kkt, solve_sparse
from mesocircuit.synthesis.outfb.maps import OutputFeedbackMaps, h2_cost, residuals
from mesocircuit.synthesis.outfb.measurement import Measurement, measurement, parse_sensed
from mesocircuit.synthesis.outfb.qp import (EQUATION_NAMES, FAMILIES, OutputFeedbackSupports, QPData, assemble,
                                            supports)
from mesocircuit.synthesis.outfb.solve import synthesize_output_feedback

__all__ = ["Measurement", "measurement", "parse_sensed", "OutputFeedbackMaps", "OutputFeedbackSupports",
           "supports", "assemble", "QPData", "solve_kkt", "solve_sparse", "KKTInfeasible",
           "synthesize_output_feedback", "FAMILIES", "EQUATION_NAMES", "OUTFB_SOLVERS", "h2_cost", "residuals",
           "solve_assembled", "feasible"]
