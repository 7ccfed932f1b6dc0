"""The paper's question made quantitative: keep one synthesized closed loop, refine its controller
(synthesis/refine.py) at a range of equation weights w_eq, compile each refined controller, and measure
its circuit (memory, communicative IFPs, sensor-sharing links, multiply-adds) against the closed-loop
cost its loop with the plant achieves. Small w_eq buys a smaller circuit with a worse loop; large w_eq
holds the loop at the synthesized one. `refine_sweep(maps, ...)` returns the rows and draws the curve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesocircuit.core.errors import InputError, MesocircuitError

__all__ = ["RefineSweep", "refine_sweep", "DEFAULT_WEIGHTS"]

DEFAULT_WEIGHTS = (1.0, 2.0, 3.0, 5.0, 10.0, 30.0, 100.0, 1000.0)
_MAX_POINTS = 64


@dataclass(frozen=True, eq=False)
class RefineSweep:
    """`rows`: one dict per equation weight (equation_weight, memory, communicative_ifp, predictive_ifp,
    sensor_sharing_links, multiply_adds, normalized_cost, internal_radius, stable, max_miss; a refinement
    that failed has `error` instead); `target`: the synthesized design's circuit and cost, same keys."""

    rows: tuple
    target: dict
    order: int
    objective: str
    plant: str

    def figure(self):
        """Circuit size against closed-loop cost, one point per weight (the synthesized design as a star)."""
        from matplotlib.figure import Figure
        from mesocircuit.figures.render import plain_text

        ok = sorted((r for r in self.rows if "error" not in r and r["stable"]), key=lambda r: r["normalized_cost"])
        fig = Figure(figsize=(6.4, 5.0), layout="constrained")
        ax = fig.add_subplot(1, 1, 1)
        series = (("memory", "memory (cells + link elements)", "o-"),
                  ("communicative_ifp", "communicative IFPs", "s-"), ("multiply_adds", "multiply-adds / step", "^-"))
        for key, label, style in series:
            xs = [r["normalized_cost"] for r in ok]
            ys = [r[key] for r in ok]
            line, = ax.plot(xs, ys, style, label=f"refined Tc = {self.order}: {label}", markersize=5)
            ax.plot([self.target["normalized_cost"]], [self.target[key]], "*", color=line.get_color(), markersize=12)
        ax.plot([], [], "*", color="0.3", markersize=12, label=f"synthesized controller (T = {self.target['horizon']})")
        ax.set_yscale("symlog", linthresh=1.0)     # 0 (no communicative IFP left) stays on the axis
        ax.set_ylim(bottom=0)
        ax.set_xlabel("normalized cost J / J_LQR of the implemented loop")
        ax.set_ylabel("circuit size (symmetric log scale)")
        ax.set_title(plain_text(f"{self.plant}: circuit size against closed-loop cost ({self.objective} refinement)"),
                     fontsize=9)
        unstable = sum(1 for r in self.rows if "error" in r or not r["stable"])
        if unstable:
            ax.text(0.99, 0.02, f"{unstable} weight(s) gave an unstable or failed loop (not drawn)",
                    transform=ax.transAxes, ha="right", va="bottom", fontsize=7, color="tab:red")
        fig.legend(fontsize=7, loc="outside lower center", ncol=2)
        return fig


def _circuit(maps, tol) -> dict:
    from mesocircuit.analysis import analyze
    from mesocircuit.analysis.health import numerical_health
    from mesocircuit.analysis.report import sensor_sharing
    from mesocircuit.realizations.compile import compile_maps

    compiled = compile_maps(maps, tol=tol)
    report = analyze(compiled.graph, maps, realization_check=False)
    health = numerical_health(compiled.graph, maps)
    realized = report.pathways.realized
    return {"memory": int(report.memory.total), "communicative_ifp": int(realized["communicative_ifp"]),
            "predictive_ifp": int(realized["predictive_ifp"]), "forward": int(realized["forward"]),
            "sensor_sharing_links": sensor_sharing(report.pathways, "realized"),
            "multiply_adds": int(compiled.gains_kept),     # one multiply-add per kept gain per step
            "internal_radius": None if health.spectral_radius is None else float(health.spectral_radius),
            "stable": health.stable}


def refine_sweep(maps, order: int = 2, objective: str = "group", weights=DEFAULT_WEIGHTS, stability_weight: float = 1.0,
                 locality=None, comm_speed=None, tol: float | None = None) -> RefineSweep:
    """Refine one closed loop at each equation weight and measure every refined circuit.

    Parameters
    ----------
    maps : ClosedLoopMaps
        State-feedback SLS maps (the synthesized closed loop).
    order : int, default 2
        The refined controllers' order Tc.
    objective : {"l1", "eps1", "group"}, default "group"
        Refinement's sparsity objective (RefineProblem).
    weights : sequence of float, default DEFAULT_WEIGHTS
        The equation weights w_eq, 1 to 64 of them.
    stability_weight : float, default 1.0
        w_stab of every refinement.
    locality : int, optional
        The refined controllers' locality d (None: no bound).
    comm_speed : float, optional
        Their communication speed c (None: instantaneous).
    tol : float, optional
        The compile tolerance (None: the compiler's default).

    Returns
    -------
    RefineSweep
        ``rows`` (one per weight: memory, communicative and predictive IFPs, sensor-sharing links,
        multiply-adds, normalized cost, internal radius, stable, largest miss; a failed refinement has
        ``error`` instead), ``target`` (the synthesized circuit, same keys) and ``figure()``.

    Raises
    ------
    InputError
        No weight, or more than 64.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> spec = mc.load_spec(mc.example_path("paper_ring.toml"))
    >>> maps = mc.synthesize(spec.plant, spec.problem, spec.settings)
    >>> sweep = mc.refine_sweep(maps, order=2, weights=(1000.0,), locality=2, comm_speed=1)
    >>> sweep.rows[0]["memory"] < sweep.target["memory"]
    True
    """
    from mesocircuit.realizations.compile import DEFAULT_TOL
    from mesocircuit.synthesis.refine import RefineProblem, refine_controller

    weights = tuple(float(w) for w in weights)
    if not weights or len(weights) > _MAX_POINTS:
        raise InputError(f"refine_sweep takes 1 to {_MAX_POINTS} equation weights, got {len(weights)}")
    tol = DEFAULT_TOL if tol is None else tol
    target = dict(_circuit(maps, tol), normalized_cost=maps.normalized_cost, horizon=int(maps.horizon))
    rows = []
    for w in weights:
        problem = RefineProblem(order=order, objective=objective, equation_weight=w, stability_weight=stability_weight,
                                locality=locality, comm_speed=comm_speed)
        try:
            refined = refine_controller(maps, problem)
        except MesocircuitError as exc:
            rows.append({"equation_weight": w, "error": str(exc).splitlines()[0]})
            continue
        row = dict(_circuit(refined, tol), equation_weight=w, max_miss=refined.refine.max_miss,
                   normalized_cost=refined.normalized_cost if refined.normalized_cost is not None else math.nan)
        rows.append(row)
    return RefineSweep(rows=tuple(rows), target=target, order=int(order), objective=objective, plant=maps.plant.name)
