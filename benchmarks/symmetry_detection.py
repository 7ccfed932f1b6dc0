"""How long the node-symmetry search (synthesis.symmetry) and the Fourier LQR reference take at 10^5
nodes: where the search must fail fast (a jittered ring, a jittered torus, an open grid) and where it
must find the 2-D lattice (a homogeneous 316 x 316 torus). Prints the best of --repeat runs.

Usage: python benchmarks/symmetry_detection.py [--nodes 100000] [--side 316] [--repeat 3]
"""

import argparse
import time

from mesocircuit.synthesis import SynthesisProblem, grid, ring
from mesocircuit.synthesis.lqr_fourier import fourier_lqr_cost
from mesocircuit.synthesis.weights import weight_matrices
from mesocircuit.linalg.symmetry import _candidates, node_symmetry


def _best(fn, repeat):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, default=100000)
    parser.add_argument("--side", type=int, default=316)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    n, s = args.nodes, args.side
    plants = [(f"jittered ring n={n}", ring(n, jitter=0.1, seed=0)),
              (f"homogeneous ring n={n}", ring(n)),
              (f"jittered torus {s}x{s}", grid(s, s, periodic=True, actuated="all", jitter=0.1, seed=0)),
              (f"open grid {s}x{s}", grid(s, s, actuated="all")),
              (f"homogeneous torus {s}x{s}", grid(s, s, periodic=True, actuated="all"))]
    for label, plant in plants:
        Q, Ru = weight_matrices(plant, SynthesisProblem())
        candidates = len(_candidates(plant.n_nodes, plant.n_states, False))
        seconds, lattice = _best(lambda: node_symmetry(plant, Q, Ru), args.repeat)
        line = f"{label:28s} {candidates:4d} candidate lattices  detection {seconds * 1e3:7.1f} ms  -> "
        if lattice is None:
            print(line + "no symmetry")
            continue
        ref_s, (cost, cells, size) = _best(lambda: fourier_lqr_cost(plant, Q, Ru, lattice), args.repeat)
        print(line + f"{lattice.describe()}; Fourier J_LQR {cost:.6f} ({cells} DAREs, {size}-state cells) "
                     f"in {ref_s:.2f} s")


if __name__ == "__main__":
    main()
