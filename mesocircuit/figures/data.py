"""What the paper's figures show, computed from this program's own results (nothing is drawn
here): impulse responses of LQR, M-Design and SLS simulated on their compiled graphs, the sparsity of
M(1) and R(2), one node's memory patch, and the IFP / forward-path counts over actuator density.
Indices are 0-based."""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from types import MappingProxyType
from typing import Mapping

import numpy as np

from mesocircuit.analysis import MemoryPatch, memory_patch
from mesocircuit.realizations.compile import CompiledController
from mesocircuit.spec.controller import compile_spec, synthesize_spec
from mesocircuit.core.errors import InfeasibleError, InputError, SolverError
from mesocircuit.graph.execute import simulate
from mesocircuit.core.methods import METHOD_TITLES, METHODS, Method
from mesocircuit.spec import Spec
from mesocircuit.synthesis import ClosedLoopMaps

__all__ = ["FigureSet", "FigureData", "ImpulseResponse", "SparsityPattern", "RatioPoint", "figure_data", "METHODS",
           "METHOD_TITLES", "FIGURE_MAX_NODES", "RATIO_SPACINGS", "RATIO_BASE_LOCALITY", "RATIO_MAX_HORIZON",
           "RATIO_SPECTRAL_RADIUS"]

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


def figure_data(spec: Spec, impulse_node: int = 3, ratio_nodes: int = 64, *, memory_node: int | None = None,
                ratio_spacings=RATIO_SPACINGS, ratio_locality: int | None = None,
                ratio_spectral_radius: float = RATIO_SPECTRAL_RADIUS,
                ratio_horizon: int | None = None) -> FigureData:
    """Synthesize, compile and simulate what the figures show (nothing is drawn or written).

    The impulse, sparsity and memory figures use the spec's plant and problem (LQR and M-Design
    replace only the method). The ratio sweep is the paper's experiment on its own ring of
    `ratio_nodes` nodes: SLS, c = 1, a = 0, truncated, T = min(spec's T, 20), spectral radius
    `ratio_spectral_radius`; `ratio_locality` None gives each spacing s the tightest locality its
    actuators admit, max(2, s) (a disturbance next to an actuator spreads to nodes that only the
    actuator s hops away can stop); an integer fixes d for every spacing."""
    if not isinstance(spec, Spec):
        raise InputError(f"figure_data needs a Spec (from mesocircuit.spec.load_spec), got {type(spec).__name__}")
    plant = spec.plant
    if plant.n_nodes > FIGURE_MAX_NODES:
        raise InputError(f"the figures draw every node, so they are made for plants up to {FIGURE_MAX_NODES} "
                         f"nodes; this plant has {plant.n_nodes}. Use `mesocircuit compile` for large plants, "
                         f"or draw the figures for a smaller instance (--nodes)")
    impulse_node = _node_index("impulse_node", impulse_node, plant.n_nodes)
    memory_node = impulse_node if memory_node is None else _node_index("memory_node", memory_node, plant.n_nodes)

    built = {m: compile_spec(spec, problem=spec.problem.replace(method=m)) for m in METHODS}
    maps = {m: built[m].maps for m in METHODS}
    controllers = {m: built[m].compiled for m in METHODS}
    impulse = {m: _impulse_response(maps[m], controllers[m], impulse_node) for m in METHODS}
    sparsity = {m: SparsityPattern(method=m, M1=_mask(maps[m].M[1]), R2=_mask(maps[m].R[2])) for m in METHODS}

    memory_method = spec.problem.method
    patch = memory_patch(controllers[memory_method].graph, memory_node)

    skipped = ()
    if spec.values.get("plant.kind", "ring") == "ring":   # the paper's experiment, on a ring of ratio_nodes
        ratio_plant = "ring"
        horizon = min(spec.problem.T, RATIO_MAX_HORIZON) if ratio_horizon is None else ratio_horizon
        ratio = _ratio_sweep(ratio_nodes, tuple(ratio_spacings), ratio_locality, ratio_spectral_radius, horizon,
                             spec.settings.solver, spec.compile_tol)
    else:   # any other plant: its own, with its own problem, thinning its actuators
        ratio_plant = "plant"
        horizon = spec.problem.T if ratio_horizon is None else ratio_horizon
        ratio, skipped = _plant_ratio_sweep(spec, tuple(ratio_spacings), ratio_locality, int(horizon),
                                            first=(maps[Method.SLS], controllers[Method.SLS]))
        ratio_spectral_radius = float("nan")   # the plant's own A: not a parameter of this sweep
    return FigureData(spec=spec, impulse_node=impulse_node, impulse=MappingProxyType(impulse),
                      sparsity=MappingProxyType(sparsity), memory_method=memory_method, memory_node=memory_node,
                      memory_patch=patch, ratio=ratio, ratio_locality=ratio_locality,
                      ratio_spectral_radius=float(ratio_spectral_radius),
                      ratio_horizon=int(horizon), controllers=MappingProxyType(controllers),
                      ratio_plant=ratio_plant, ratio_skipped=tuple(skipped))


def _plant_ratio_sweep(spec: Spec, spacings, locality, horizon: int, first) -> tuple:
    """The IFP sweep on the spec's own plant: for each spacing s, SLS with the spec's problem (locality
    `locality` if given, horizon `horizon`) on the plant keeping actuators 0, s, 2s, ... (in B's column
    order). Returns (points, skipped): a density whose problem is infeasible is skipped with its reason."""
    import dataclasses

    from mesocircuit.analysis import count_pathways

    if not spacings or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 1 for s in spacings):
        raise InputError(f"ratio_spacings must be positive integers (keep every s-th actuator), got {spacings!r}")
    plant = spec.plant
    m = plant.n_inputs
    problem = spec.problem.replace(method=Method.SLS, horizon=int(horizon))
    if locality is not None:
        problem = problem.replace(locality=locality)
    points, skipped = [], []
    for s in dict.fromkeys(int(s) for s in spacings):   # each spacing once, in the order given
        if s > 1 and s >= m:
            skipped.append((s, f"the plant has {m} actuator(s): every {_ordinal(s)} one is actuator 0 alone "
                               f"or the same as a smaller spacing"))
            continue
        keep = np.arange(0, m, s)
        if s == 1 and problem == spec.problem.replace(method=Method.SLS) and first is not None:
            maps, compiled = first   # the figures' own SLS controller
        else:
            B = plant.B[:, keep] if hasattr(plant.B, "toarray") else np.asarray(plant.B)[:, keep]
            sub = dataclasses.replace(plant, B=B, actuator_node=np.asarray(plant.actuator_node)[keep])
            try:
                maps = synthesize_spec(spec, plant=sub, problem=problem)
            except (InfeasibleError, SolverError) as exc:   # this density has no (solvable) design: say so
                skipped.append((s, _first_sentence(str(exc))))
                continue
            compiled = compile_spec(spec, maps=maps).compiled
        counts = count_pathways(compiled.graph, maps)
        points.append(RatioPoint(spacing=s, n_nodes=plant.n_nodes, n_actuators=int(keep.size),
                                 locality=problem.locality, allowed=MappingProxyType(dict(counts.allowed)),
                                 realized=MappingProxyType(dict(counts.realized)),
                                 ratio=MappingProxyType(dict(counts.ratio)), normalized_cost=maps.normalized_cost,
                                 actuator_node=tuple(int(v) for v in np.asarray(plant.actuator_node)[keep])))
    return tuple(points), tuple(skipped)


def _node_index(name: str, value, n_nodes: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{name} must be an integer node index (0-based), got {value!r}")
    if not 0 <= value < n_nodes:
        raise InputError(f"{name} = {value} is out of range: the plant has nodes 0..{n_nodes - 1} (0-based)")
    return int(value)


def _mask(matrix) -> np.ndarray:
    mask = (matrix != 0)
    return np.asarray(mask.toarray() if hasattr(mask, "toarray") else mask, dtype=bool)


def _impulse_response(maps: ClosedLoopMaps, controller: CompiledController, node: int) -> ImpulseResponse:
    plant = maps.plant
    states = np.flatnonzero(plant.state_node == node)
    # w(0) = e_node: a unit disturbance on the node's (first) state, as in the paper's scalar ring
    w = np.zeros((maps.horizon + 1, plant.n_states))
    w[0, states[0]] = 1.0
    trace = simulate(controller.graph, w)
    return ImpulseResponse(method=maps.method, node=node, state=int(states[0]), x=trace.x, u=trace.u,
                           normalized_cost=maps.normalized_cost, h2_cost=float(maps.h2_cost),
                           state_node=np.asarray(plant.state_node), actuator_node=np.asarray(plant.actuator_node))


def _ratio_sweep(n_nodes, spacings, locality, spectral_radius, horizon, solver, tol) -> tuple:
    if isinstance(n_nodes, bool) or not isinstance(n_nodes, (int, np.integer)) or n_nodes < 3:
        raise InputError(f"ratio_nodes must be an integer >= 3 (a ring), got {n_nodes!r}")
    if not spacings or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 1 for s in spacings):
        raise InputError(f"ratio_spacings must be positive integers (actuate every s-th node), got {spacings!r}")
    if max(spacings) > n_nodes:
        raise InputError(f"ratio_spacings {spacings} leave no actuator on a {n_nodes}-node ring "
                         f"beyond node 0; use ratio_nodes >= {max(spacings)}")
    # one sweep over the densities (mesocircuit.experiments.sweeps), one row per spacing
    from mesocircuit.experiments.sweeps import sweep
    from mesocircuit.spec import spec_from_options

    base = spec_from_options(source="<ifp_ratio figure>", kind="ring", nodes=int(n_nodes),
                             spectral_radius=float(spectral_radius), method="sls", horizon=int(horizon),
                             comm_speed=1, act_delay=0, fir=False, solver=solver, tol=tol)
    localities = [max(RATIO_BASE_LOCALITY, int(s)) if locality is None else locality for s in spacings]
    rows = sweep(base, points=[{"actuated": list(range(0, int(n_nodes), int(s))), "locality": d}
                               for s, d in zip(spacings, localities)], workers=1, progress=False).rows
    points = []
    for s, d, row in zip(spacings, localities, rows):
        if not row["feasible"]:
            where = f"{n_nodes}-node ring actuated at every {_ordinal(int(s))} node"
            raise InfeasibleError(f"ifp_ratio figure, {where} (d = {d}, spectral radius {spectral_radius:g}): "
                                  f"infeasible", row["cause"],
                                  "choose ratio_spectral_radius, ratio_locality or ratio_spacings")
        realized = {k: row[k] for k in ("forward", "predictive_ifp", "communicative_ifp")}
        allowed = {"forward": row["allowed_forward"], "predictive_ifp": row["allowed_predictive_ifp"],
                   "communicative_ifp": row["allowed_communicative_ifp"]}
        points.append(RatioPoint(spacing=int(s), n_nodes=int(n_nodes), n_actuators=len(row["actuated"]),
                                 locality=d, allowed=MappingProxyType(allowed), realized=MappingProxyType(realized),
                                 ratio=MappingProxyType({"allowed": row["allowed_ratio"], "realized": row["ratio"]}),
                                 normalized_cost=row["normalized"]))
    return tuple(points)


def _first_sentence(text: str, limit: int = 110) -> str:
    line = text.strip().splitlines()[0] if text.strip() else "no design"
    return line if len(line) <= limit else line[:limit - 3].rstrip() + "..."


def _ordinal(s: int) -> str:
    suffix = "th" if 10 <= s % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(s % 10, "th")
    return f"{s}{suffix}"
