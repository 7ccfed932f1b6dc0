"""Per-link ablation of a 256-node ring (the paper's problem: actuators on even nodes, d = 2, c = 1,
a = 0, T = 20, truncated): every communicative link removed in turn (about 1000 ablations),
stability and H2 cost ratio of each. Prints the timings; the target is 60 s on 2 cores.

    .venv/bin/python benchmarks/ablation_speed.py [--nodes 256] [--groups links]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from mesocircuit.realizations.compile import compile_maps
from mesocircuit.experiments import ablate
from mesocircuit.synthesis import SynthesisProblem, ring, synthesize


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--nodes", type=int, default=256)
    ap.add_argument("--groups", default="links", help="comma list of classes,nodes,links")
    args = ap.parse_args()
    n = args.nodes
    t0 = time.perf_counter()
    plant = ring(n, spectral_radius=1.8, actuated=list(range(0, n, 2)))
    problem = SynthesisProblem(method="sls", horizon=20, locality=2, comm_speed=1, act_delay=0, fir=False)
    maps = synthesize(plant, problem)
    graph = compile_maps(maps).graph
    t1 = time.perf_counter()
    res = ablate(graph, groups=tuple(args.groups.split(",")))
    t2 = time.perf_counter()
    entries = res.entries
    stable = [e for e in entries if e.stable]
    ratios = np.array([e.cost_ratio for e in stable])
    print(f"ring({n}), T = 20, d = 2, c = 1: {graph.n_blocks:,} blocks; cpu count {os.cpu_count()}")
    print(f"  synthesis + compile  {t1 - t0:7.2f} s")
    print(f"  ablation             {t2 - t1:7.2f} s for {len(entries)} ablations "
          f"({1e3 * (t2 - t1) / max(len(entries), 1):.1f} ms each; target: 60 s for all)")
    print(f"  intact               H2 {res.intact_h2:.6g}, spectral radius {res.intact_spectral_radius:.4f}, "
          f"horizon {res.horizon} steps")
    print(f"  stable               {len(stable)} of {len(entries)}; cost ratio min {ratios.min(initial=np.inf):.6g} "
          f"median {np.median(ratios) if ratios.size else float('nan'):.6g} max {ratios.max(initial=0):.6g}")
    print(f"  horizons             {sorted({e.horizon for e in stable})}")
    print(f"  radius method        {res.radius_method}")


if __name__ == "__main__":
    main()
