"""Experiments on compiled controllers: ablation of pathways (which IFPs the loop needs), parameter
sweeps over spec keys, and the tolerance-price curve."""

from mesocircuit.experiments.ablation import Ablation, AblationResult, ablate, ablate_blocks, ablation_targets
from mesocircuit.experiments.sweep import SweepResult, sweep, tolerance_price

__all__ = ["Ablation", "AblationResult", "SweepResult", "ablate", "ablate_blocks", "ablation_targets", "sweep",
           "tolerance_price"]
