"""The paper's figures through the Python API: load paper_ring.toml (beside this file), draw the impulse
responses, the sparsity of M(1) and R(2), node 3's memory patch and the IFP / forward-path counts
over actuator density into out/figures, and print the costs and counts behind them.

Run:  python -m mesocircuit.examples.paper_ring   (or, in a checkout, .venv/bin/python examples/paper_ring.py)
"""

from pathlib import Path

from mesocircuit.core.methods import METHOD_TITLES, METHODS
from mesocircuit.experiments.paper_figures import write_figures
from mesocircuit.spec import load_spec

SPEC = Path(__file__).resolve().parent / "paper_ring.toml"
OUT = Path("out") / "figures"


def main() -> None:
    spec = load_spec(SPEC)
    figures = write_figures(spec, OUT, impulse_node=3, ratio_nodes=64)
    print(f"{spec.plant.name} from {SPEC.name}: costs of the three methods (normalized by LQR)")
    for method in METHODS:
        r = figures.impulse[method]
        print(f"  {METHOD_TITLES[method]:<9} H2 {r.h2_cost:9.4f}   normalized {r.normalized_cost:.4f}")
    patch = figures.memory_patch
    print(f"memory patch at node {patch.node} (0-based, {figures.memory_method}): {int(patch.held.sum())} cells, "
          f"sources {patch.sources.tolist()}, link latencies {patch.latency.tolist()}")
    print(f"pathways on a {figures.ratio[0].n_nodes}-node ring (SLS, spectral radius "
          f"{figures.ratio_spectral_radius:g}, T = {figures.ratio_horizon}; realized, allowed in brackets)")
    print("  density  actuators  d   forward  predictive  communicative  IFP/forward")
    for p in figures.ratio:
        cell = {k: f"{p.realized[k]} ({p.allowed[k]})" for k in p.realized}
        print(f"  {str(p.density):<8} {p.n_actuators:>9} {p.locality:>3}   {cell['forward']:<8} "
              f"{cell['predictive_ifp']:<11} {cell['communicative_ifp']:<14} {p.ratio['realized']:g}")
    for path in figures.paths:
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
