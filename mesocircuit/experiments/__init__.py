"""Experiments on compiled controllers: ablation of pathways (which IFPs the loop needs), parameter
sweeps over spec keys, and the tolerance-price curve. Names load on first use, so that the CLI's
parser (which imports experiments.commands) stays light."""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Ablation": "ablation", "AblationResult": "ablation", "ablate": "ablation", "ablate_blocks": "ablation",
    "ablation_targets": "ablation", "SweepResult": "sweeps", "sweep": "sweeps", "tolerance_price": "sweeps",
    "RefineSweep": "refine_sweep", "refine_sweep": "refine_sweep",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'mesocircuit.experiments' has no attribute {name!r}")
    return getattr(importlib.import_module(f"mesocircuit.experiments.{module}"), name)
