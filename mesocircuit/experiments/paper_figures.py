"""The paper's figures computed and written from this program's own results: `figure_data` synthesizes,
compiles and simulates what the figures show and runs the IFP sweep over actuator density (experiments/sweeps.py);
`write_figures` draws them (figures/draw.py), with the tolerance-price curve for SLS, as PNG and SVG written
atomically, and returns the data with the paths. Indices are 0-based."""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType

import numpy as np

from mesocircuit.analysis import memory_patch
from mesocircuit.core.errors import InfeasibleError, InputError, SolverError
from mesocircuit.core.methods import METHODS, Method
from mesocircuit.experiments.sweeps import sweep, tolerance_price
from mesocircuit.figures.data import (FIGURE_MAX_NODES, RATIO_BASE_LOCALITY, RATIO_MAX_HORIZON,
                                      RATIO_SPACINGS, RATIO_SPECTRAL_RADIUS, FigureData, FigureSet, ImpulseResponse,
                                      RatioPoint, SparsityPattern, ordinal)
from mesocircuit.figures.draw import (draw_impulse, draw_memory_patch, draw_ratio, draw_sparsity,
                                      draw_tolerance_price, problem_line)
from mesocircuit.figures.render import render
from mesocircuit.graph.execute import simulate
from mesocircuit.io.atomic import atomic_write_all
from mesocircuit.realizations.compile import CompiledController
from mesocircuit.spec import Spec, spec_from_options
from mesocircuit.spec.controller import compile_spec, synthesize_spec
from mesocircuit.synthesis import ClosedLoopMaps

__all__ = ["figure_data", "write_figures", "TOLERANCE_GRID"]

# the tolerance-price curve's grid (log; the default 1e-10 sits inside it)
TOLERANCE_GRID = (1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 1e-1)


def write_figures(spec: Spec, out_dir, impulse_node: int = 3, ratio_nodes: int = 64, *, dpi: int = 150,
                  **options) -> FigureSet:
    """Compute the figure data (see figure_data; `options` are its keyword options), draw
    impulse, sparsity, memory_patch, ifp_ratio and (for SLS) tolerance_price as PNG and SVG into `out_dir` (created if
    missing) and return the data with the written paths. Every figure is drawn before any file
    is written, and each file is written to a temporary name and then renamed into place."""
    data = figure_data(spec, impulse_node=impulse_node, ratio_nodes=ratio_nodes, **options)
    figures = {"impulse": draw_impulse(data), "sparsity": draw_sparsity(data),
               "memory_patch": draw_memory_patch(data), "ifp_ratio": draw_ratio(data)}
    if spec.problem.method == Method.SLS:  # the tolerance-price curve (mesocircuit.experiments.sweeps)
        figures["tolerance_price"] = draw_tolerance_price(tolerance_price(spec, TOLERANCE_GRID), title=(
            f"Tolerance-price curve: what coarser tolerances save and what they cost\n{problem_line(spec)} "
            f"(0-based)"))
    out_dir = Path(out_dir)
    payloads = {}
    for name, fig in figures.items():
        for fmt in ("png", "svg"):
            payloads[out_dir / f"{name}.{fmt}"] = render(fig, fmt, dpi)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_all(payloads)  # one unit: all the figures or none
    fields = {f: getattr(data, f) for f in FigureData.__dataclass_fields__}
    return FigureSet(paths=list(payloads), **fields)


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
            skipped.append((s, f"the plant has {m} actuator(s): every {ordinal(s)} one is actuator 0 alone "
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
    base = spec_from_options(source="<ifp_ratio figure>", kind="ring", nodes=int(n_nodes),
                             spectral_radius=float(spectral_radius), method="sls", horizon=int(horizon),
                             comm_speed=1, act_delay=0, fir=False, solver=solver, tol=tol)
    localities = [max(RATIO_BASE_LOCALITY, int(s)) if locality is None else locality for s in spacings]
    rows = sweep(base, points=[{"actuated": list(range(0, int(n_nodes), int(s))), "locality": d}
                               for s, d in zip(spacings, localities)], workers=1, progress=False).rows
    points = []
    for s, d, row in zip(spacings, localities, rows):
        if not row["feasible"]:
            where = f"{n_nodes}-node ring actuated at every {ordinal(int(s))} node"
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
