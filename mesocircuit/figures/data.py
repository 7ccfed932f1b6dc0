"""What the paper's figures show (nothing is computed or drawn here; experiments/paper_figures.py computes it
from this program's own results): impulse responses of LQR, M-Design and SLS simulated on their compiled
graphs, the sparsity of M(1) and R(2), one node's memory patch, and the IFP / forward-path counts over
actuator density. Indices are 0-based."""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from typing import Mapping

import numpy as np

from mesocircuit.analysis import MemoryPatch
from mesocircuit.realizations.compile import CompiledController
from mesocircuit.spec import Spec

__all__ = ["FigureSet", "FigureData", "ImpulseResponse", "SparsityPattern", "RatioPoint", "FIGURE_MAX_NODES",
           "RATIO_SPACINGS", "RATIO_BASE_LOCALITY", "RATIO_MAX_HORIZON", "RATIO_SPECTRAL_RADIUS", "ordinal"]

# the figures draw every node and every gain; beyond this they stop being readable (use `compile`)
FIGURE_MAX_NODES = 1000

# the IFP-ratio sweep (the paper's section 4 claim): SLS on a ring with c = 1, a = 0, truncated
RATIO_SPACINGS = (1, 2, 4, 8)
RATIO_BASE_LOCALITY = 2
RATIO_MAX_HORIZON = 20
# with a = 1.8 the ring is not stabilizable from every 4th node (an uncontrollable mode at
# 0.6 (1 + 2 cos(pi/4)) = 1.45); every 8th node needs a < 3 / (1 + 2 cos(pi/8)) = 1.05
RATIO_SPECTRAL_RADIUS = 1.0

# ------------------------------------------------------------------ data

@dataclass(frozen=True, eq=False)
class ImpulseResponse:
    """One method's response to w(0) = e_`state` (the first state of `node`), simulated on its compiled
    graph: `x` (steps, n_states) and `u` (steps, n_inputs) are the Trace arrays, row k = time step k = 0..T."""

    method: str
    node: int
    state: int
    x: np.ndarray
    u: np.ndarray
    normalized_cost: float | None
    h2_cost: float
    state_node: np.ndarray
    actuator_node: np.ndarray


@dataclass(frozen=True, eq=False)
class SparsityPattern:
    """Nonzero masks of the solved M(1) (n_inputs x n_states; K for LQR) and R(2) (n_states x
    n_states; A + BK for LQR)."""

    method: str
    M1: np.ndarray
    R2: np.ndarray


@dataclass(frozen=True, eq=False)
class RatioPoint:
    """One actuator density of the IFP sweep: a ring of `n_nodes` actuated at every `spacing`-th
    node from node 0 (or the user's plant keeping every `spacing`-th of its actuators, `actuator_node`),
    solved with locality `locality`; `allowed` / `realized` / `ratio` are the count_pathways results of
    its compiled graph."""

    spacing: int
    n_nodes: int
    n_actuators: int
    locality: int | None
    allowed: Mapping
    realized: Mapping
    ratio: Mapping
    normalized_cost: float | None
    actuator_node: tuple = ()

    @property
    def density(self) -> Fraction:
        return Fraction(1, self.spacing)


@dataclass(frozen=True, eq=False)
class FigureData:
    """Everything the figures show. `controllers[method]` are the compiled graphs behind
    `impulse` and `sparsity`; `memory_patch` is the patch of `memory_node` in the graph of the
    spec's own method (`memory_method`); `ratio` holds one point per actuator density, swept on
    `ratio_plant`: "ring" (the paper's experiment on a generated ring, for ring specs) or "plant" (the
    spec's own plant and problem, keeping every s-th of its actuators); `ratio_skipped` holds
    (spacing, reason) for the densities the plant's problem is infeasible at."""

    spec: Spec
    impulse_node: int
    impulse: Mapping[str, ImpulseResponse]
    sparsity: Mapping[str, SparsityPattern]
    memory_method: str
    memory_node: int
    memory_patch: MemoryPatch
    ratio: tuple
    ratio_locality: int | None
    ratio_spectral_radius: float
    ratio_horizon: int
    controllers: Mapping[str, CompiledController]
    ratio_plant: str = "ring"
    ratio_skipped: tuple = ()


@dataclass(frozen=True, eq=False)
class FigureSet(FigureData):
    """FigureData plus `paths`: the files written (PNG and SVG of each figure, in that order)."""

    paths: list = field(default_factory=list)


def ordinal(s: int) -> str:
    """s as an English ordinal: 1st, 2nd, 3rd, 4th, 11th, 21st ..."""
    suffix = "th" if 10 <= s % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(s % 10, "th")
    return f"{s}{suffix}"
