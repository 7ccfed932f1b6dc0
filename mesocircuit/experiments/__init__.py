"""Experiments on compiled controllers: ablation of pathways (which IFPs the loop needs), parameter
sweeps over spec keys, and the tolerance-price curve."""

from mesocircuit.experiments.ablation import Ablation, AblationResult, ablate, ablation_targets

__all__ = ["Ablation", "AblationResult", "ablate", "ablation_targets"]
