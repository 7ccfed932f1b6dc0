"""`compare` on a 10^4-node ring (the paper's problem: A = (1.8/3)(I + ring adjacency), actuators on
the even nodes, d = 2, c = 1, a = 0, T = 20, truncated) against one compile of it (`mesocircuit
compile`'s work: synthesis, compile, analysis, realization check, health). The realizations share one
synthesis, so compare should take at most 4 x one compile. Prints both times and the ratio.

--output-feedback also times compare with the output-feedback row (every node sensed, sigma_v = 0.1:
its own synthesis, compile, pathways, memory, health and implemented H2 on top) against one
output-feedback compile (`compile --feedback output`).

    .venv/bin/python benchmarks/compare.py [--nodes 10000] [--output-feedback]
"""

from __future__ import annotations

import argparse
import os
import time

from mesocircuit.experiments.compare import compare
from mesocircuit.pipeline import run
from mesocircuit.spec import spec_from_options


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--nodes", type=int, default=10_000)
    ap.add_argument("--output-feedback", action="store_true", help="also time compare --feedback output")
    args = ap.parse_args()
    spec = spec_from_options(kind="ring", nodes=args.nodes, spectral_radius=1.8, actuated="even", method="sls",
                             horizon=20, locality=2, comm_speed=1, act_delay=0, fir=False, quiet=True)
    t0 = time.perf_counter()
    result = run(spec)
    t1 = time.perf_counter()
    comparison = compare(spec)
    t2 = time.perf_counter()
    one, both = t1 - t0, t2 - t1
    print(f"ring({args.nodes}), T = 20, d = 2, c = 1, a = 0: {result.compiled.graph.n_blocks:,} blocks (patch); "
          f"cpu count {os.cpu_count()}")
    print(f"  one compile (synthesis {result.maps.solve_time:.2f} s included)  {one:8.2f} s")
    print(f"  compare, {len(comparison.rows)} realizations                 {both:8.2f} s")
    print(f"  ratio                                      {both / one:8.2f}  (target <= 4)")
    print(comparison.table())
    if args.output_feedback:
        from mesocircuit.pipeline import run

        t0 = time.perf_counter()
        run(spec.with_overrides(feedback="output", sensed="all", measurement_noise=0.1))
        t1 = time.perf_counter()
        both = compare(spec.with_overrides(feedback="output"))
        t2 = time.perf_counter()
        print(f"  one output-feedback compile                {t1 - t0:8.2f} s")
        print(f"  compare --feedback output, {len(both.rows)} rows          {t2 - t1:8.2f} s")
        print(both.table())


if __name__ == "__main__":
    main()
