"""compile_maps: solved closed-loop maps -> the per-node block graph, through the realization the
caller names (mesocircuit/realizations/: LQR, M-Design, SLS patch by default, ...). This module owns
what every realization shares: the compile tolerance (which gains are kept) and the graph's metadata. Each
realization module owns the check of the maps it reads, its lowering and the price of the tolerance (its
maps-level response with the kept gains against the designed maps); every map type of synthesis/ comes
through here (realizations/base.MAPS_PROTOCOL)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mesocircuit.core.errors import InputError
from mesocircuit.core.presenters import presenter
from mesocircuit.graph.drawing import drawing, network_svg_or_none
from mesocircuit.graph.ir import GraphBuilder, SignalGraph
from mesocircuit.graph.meta import PlantInfo, Provenance
from mesocircuit.core.methods import DEFAULT_REALIZATION, Method
from mesocircuit.realizations.base import realization_for_maps
from mesocircuit.realizations.display import compiled_repr, compiled_table
from mesocircuit.synthesis.maps import ClosedLoopMaps

__all__ = ["compile_maps", "CompiledController", "DEFAULT_TOL", "check_tol"]

# gains with |g| <= DEFAULT_TOL * max|g| are not emitted: far below any physical significance,
# yet it removes the solver's round-off dust (entries of order 1e-17) from the realized counts
DEFAULT_TOL = 1e-10


@dataclass(frozen=True, eq=False)
class CompiledController:
    """A compiled controller: the signal-flow graph, the maps it realizes and what the tolerance cost.

    Returned by `compile_maps` (and inside `compile_spec` and `run` results). The maps travel
    beside the graph: the passes that need them take them as an argument. Frozen. ``view(node)``
    draws it; in a notebook it shows the interactive viewer.

    Attributes
    ----------
    graph : SignalGraph
        The compiled graph (with its plant block unless compiled without).
    maps : ClosedLoopMaps or OutputFeedbackMaps
        The closed-loop maps it realizes.
    tol : float
        The compile tolerance, relative to the largest gain.
    gains_kept, gains_dropped : int
        The gains emitted and those dropped by the tolerance.
    realization_error : float
        The largest deviation (over k <= T, every impulse) of the realized closed loop from the
        designed maps.
    max_gain : float
        The largest gain magnitude among the candidates.
    realization : str
        The realization's name ("patch", "wires", "broadcast", "plant-model", "lqr", "mdesign",
        "output-feedback").

    Examples
    --------
    >>> import mesocircuit as mc
    >>> maps = mc.synthesize(mc.ring(), mc.SynthesisProblem(locality=2, comm_speed=1))
    >>> compiled = mc.compile_maps(maps)
    >>> compiled.tol, compiled.gains_kept + compiled.gains_dropped
    (1e-10, 1152)
    >>> compiled.maps is maps, type(compiled.graph).__name__
    (True, 'SignalGraph')
    """

    graph: SignalGraph
    maps: ClosedLoopMaps
    tol: float
    gains_kept: int
    gains_dropped: int
    realization_error: float
    max_gain: float
    realization: str = "patch"

    def __repr__(self) -> str:  # one line, for notebooks and logs (realizations/display.py)
        return compiled_repr(self)

    def view(self, node: int | None = None):
        """A Drawing (shown as SVG in a notebook; .save(path), .source): the network view, or
        `node`'s full mesocircuit."""
        return drawing(self.graph, node=node)

    def _repr_html_(self) -> str:
        """The interactive viewer (the presenter `import mesocircuit` registers); a plain table when none is."""
        show = presenter("CompiledController._repr_html_")
        return compiled_table(self) if show is None else show(self)

    def _repr_svg_(self) -> str | None:  # the network view (None, i.e. text, when too large to draw)
        return network_svg_or_none(self.graph)


def compile_maps(maps, tol: float = DEFAULT_TOL, plant_block: bool = True,
                 realization: str | None = None) -> CompiledController:
    """Compile closed-loop maps into a frozen signal-flow graph: one mesocircuit per network node.

    The one compile entry for every circuit: the maps are lowered by a realization (for SLS: "patch", "wires", "broadcast" or
    "plant-model"; LQR and M-Design have one each) into blocks: per node the sensors, the delta-hat
    and x-hat summers, the delay lines, the R and M gains, the actuator summers, and the links that
    carry signals between nodes. Gains at or below `tol` times the largest gain are dropped; the
    result records what that cost.

    Parameters
    ----------
    maps : ClosedLoopMaps or OutputFeedbackMaps
        From `synthesize`, or output feedback's maps (R, N, M, L, from `compile_spec` with a
        measurement or ``synthesis.output_feedback.synthesize_output_feedback``): the realization the
        registry finds for the maps builds them.
    tol : float, default 1e-10
        The compile tolerance in [0, 1), relative to the largest gain: gains with
        abs(g) <= tol * max abs(g) are not emitted.
    plant_block : bool, default True
        Add the plant block, so that the graph can be executed in closed loop (`simulate`).
    realization : str, optional
        The realization's name (None: the method's default, "patch" for SLS).

    Returns
    -------
    CompiledController

    Raises
    ------
    TypeError
        `maps` is neither ClosedLoopMaps nor OutputFeedbackMaps.
    InputError
        A tolerance outside [0, 1), maps of a method that cannot be compiled, or a realization the
        method does not offer.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> maps = mc.synthesize(mc.ring(), mc.SynthesisProblem(locality=2, comm_speed=1))
    >>> compiled = mc.compile_maps(maps)
    >>> compiled.realization, compiled.gains_kept, compiled.graph.n_nodes
    ('patch', 688, 8)
    >>> compiled.realization_error < 1e-8
    True
    >>> mc.compile_maps(maps, realization="wires").realization
    'wires'
    """
    real = realization_for_maps(maps, realization)   # refuses maps no realization builds, an unknown method or name
    tol = check_tol(tol)
    real.check_maps(maps)
    method = Method(maps.method)
    gains = real.candidate_gains(maps)
    max_gain = float(np.abs(gains.value).max(initial=0.0))
    keep = np.abs(gains.value) > tol * max_gain
    if max_gain == 0.0:
        keep[:] = False
    kept = gains.subset(keep)
    dropped = int(np.count_nonzero(~keep))
    # what the lowering may cite (tolerance, gains dropped) is known now; the price of the tolerance after
    # lowering, and build() gets the whole record (the default realization is what a graph without the field means)
    provenance = replace(_provenance(maps, tol), gains_dropped=dropped,
                         realization=None if real.name == DEFAULT_REALIZATION[method] else real.name.value)
    builder = GraphBuilder(_plant_info(maps), provenance)
    real.lower(builder, maps, kept, plant_block)
    error = real.realization_error(maps, kept)
    graph = builder.build(replace(provenance, realization_error=error))
    return CompiledController(graph=graph, maps=maps, tol=float(tol), gains_kept=int(keep.sum()),
                              gains_dropped=dropped, realization_error=error,
                              max_gain=max_gain, realization=real.name.value)


# ------------------------------------------------------------------ gains

def check_tol(tol) -> float:
    """The compile tolerance as a float, or InputError: a number in [0, 1), relative to the largest
    gain (the one place this is checked; the spec parser calls it too)."""
    if isinstance(tol, (bool, np.bool_)) or not (isinstance(tol, (int, float, np.integer, np.floating))
                                                  and np.isfinite(tol) and 0 <= tol < 1):
        raise InputError(f"tol must be a number in [0, 1) (relative to the largest gain), got {tol!r}")
    return float(tol)


def _plant_info(maps: ClosedLoopMaps) -> PlantInfo:
    plant = maps.plant
    labels = tuple(getattr(plant, "node_labels", ()) or ())
    # only names the user gave (the default labels are the node numbers, which every view shows anyway)
    named = labels if labels and labels != tuple(range(plant.n_nodes)) else None
    return PlantInfo(n_states=plant.n_states, n_inputs=plant.n_inputs, n_nodes=plant.n_nodes,
                     state_node=plant.state_node, actuator_node=plant.actuator_node, A=plant.A, B=plant.B,
                     node_labels=named)


def _provenance(maps: ClosedLoopMaps, tol: float) -> Provenance:
    problem = maps.problem
    return Provenance(method=maps.method, horizon=maps.horizon, fir=bool(problem.fir), locality=problem.locality,
                      comm_speed=problem.comm_speed, act_delay=problem.act_delay,
                      sense_delay=int(problem.sense_delay), tol=float(tol),
                      # None for the default (undirected): a graph file of it is what it always was
                      locality_graph="directed" if getattr(problem, "directed", False) else None)
