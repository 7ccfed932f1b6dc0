"""Controller refinement on the paper's ring and on a swing grid: the synthesized controller beside refined
controllers of order Tc = T, 5, 2 (circuit size and closed-loop cost), and the trade-off curve of circuit
size against the implemented loop's cost over the equation weight w_eq (docs/figures/refine_tradeoff_*.png).

    python benchmarks/refine_tradeoff.py [--out docs/figures]

Prints one table per plant; every number comes from compiling the refined controller and running the
passes (memory, pathways) and the health pass on its graph; cost is J / J_LQR of the implemented loop.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import mesocircuit as mc
from mesocircuit.experiments.refine_sweep import refine_sweep
from mesocircuit.figures.render import render

ROOT = Path(__file__).resolve().parents[1]


def _row(name, maps, tol):
    compiled = mc.compile_maps(maps, tol=tol)
    rep = mc.analyze(compiled.graph, compiled.maps)
    health = mc.numerical_health(compiled.graph)
    pw = rep.pathways.realized
    return (f"  {name:<28} memory {rep.memory.total:>5}  fwd {pw['forward']:>3}  pred {pw['predictive_ifp']:>3}  "
            f"comm {pw['communicative_ifp']:>4}  gains {compiled.gains_kept:>5}  normalized {maps.normalized_cost:.6f}  "
            f"rho {health.spectral_radius:.4f}  realization error {rep.realization.max_error:.1e}")


def _plant(name):
    spec = mc.load_spec(mc.example_path(f"{name}.toml"))
    return spec, mc.synthesize(spec.plant, spec.problem, spec.settings)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    args = parser.parse_args()
    for name, refine_kw in (("paper_ring", dict(locality=2, comm_speed=1)), ("swing_grid", dict(locality=2, comm_speed=1))):
        spec, maps = _plant(name)
        print(f"{name}: {spec.plant.n_nodes} nodes, {spec.plant.n_states} states, T = {maps.horizon}")
        print(_row("synthesized", maps, spec.compile_tol))
        T = maps.horizon
        # Tc = T with the L1 objective costs minutes here (a 453 s Clarabel solve on the ring, loaded): group instead
        for order, objective, weight in ((T, "group", 10.0), (5, "group", 10.0), (2, "l1", 10.0), (2, "group", 10.0)):
            t0 = time.perf_counter()
            refined = mc.refine_controller(maps, mc.RefineProblem(order=order, objective=objective,
                                                                  equation_weight=weight, **refine_kw))
            dt = time.perf_counter() - t0
            print(_row(f"refined Tc={order} {objective} w={weight:g}", refined, spec.compile_tol) + f"  ({dt:.1f} s)")
        t0 = time.perf_counter()
        sweep = refine_sweep(maps, order=5, objective="group", **refine_kw,
                             **({} if name == "paper_ring" else {"weights": (3.0, 10.0, 100.0, 1000.0)}))
        path = Path(args.out) / f"refine_tradeoff_{name}.png"
        path.write_bytes(render(sweep.figure(), "png", 110))
        print(f"  trade-off over w_eq {[r['equation_weight'] for r in sweep.rows]} in {time.perf_counter() - t0:.1f} s:"
              f" {path}")


if __name__ == "__main__":
    main()
