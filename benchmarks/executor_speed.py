"""Vectorized executor vs the reference interpreter, and vs one bare CSR mat-vec over the same
nonzeros (the lowered step's matrices stacked: the limit of any sparse step), on the compiled n-node ring (SLS, d = 2, c = 1, T = 20).

Aims (issue 3): on n = 500, vectorized >= 100x the reference interpreter, and >= 0.3 of the bare
mat-vec's throughput. Prints the ratios; asserts nothing.
Usage: python benchmarks/executor_speed.py [--nodes 500] [--steps 400]
"""

import argparse
import time

import numpy as np
import scipy.sparse as sp

from mesocircuit.realizations.compile import compile_maps
from mesocircuit.graph import lower, simulate
from mesocircuit.synthesis import RunSettings, SynthesisProblem, ring, synthesize


def best_of(fn, repeats=5) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, default=500)
    parser.add_argument("--steps", type=int, default=400)
    args = parser.parse_args()
    maps = synthesize(ring(args.nodes), SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=20),
                      RunSettings(lqr_reference=False))
    graph = compile_maps(maps).graph
    low = lower(graph)
    rng = np.random.default_rng(0)
    w = rng.normal(size=(args.steps, maps.n_states))
    ref_steps = max(5, args.steps // 40)

    vec = best_of(lambda: simulate(low, w)) / args.steps
    ref = best_of(lambda: simulate(graph, w[:ref_steps], executor="reference"), repeats=2) / ref_steps
    agree = np.abs(simulate(low, w[:ref_steps]).x_final
                   - simulate(graph, w[:ref_steps], executor="reference").x_final).max()

    # the same nonzeros as one bare CSR mat-vec: every stage and the update stacked into one matrix
    bare = sp.csr_array(sp.vstack(list(low.stages) + [low.update], format="csr"))
    nnz, dim = bare.nnz, low.n_v
    v = rng.normal(size=dim)

    def bare_run():
        for _ in range(args.steps):
            bare @ v
    mat = best_of(bare_run) / args.steps

    print(f"ring n={args.nodes}: {graph.n_blocks:,} blocks, {graph.n_edges:,} edges; lowered step: "
          f"{nnz:,} nonzeros over a work vector of {dim:,}")
    print(f"  reference interpreter   {ref * 1e3:10.3f} ms/step")
    print(f"  vectorized executor     {vec * 1e3:10.3f} ms/step   speed-up {ref / vec:7.1f}x  (aim >= 100x)")
    print(f"  bare CSR mat-vec        {mat * 1e3:10.3f} ms/step   vectorized / bare throughput "
          f"{mat / vec:5.2f}  (aim >= 0.3)")
    print(f"  executors agree to {agree:.1e} after {ref_steps} random steps")


if __name__ == "__main__":
    main()
