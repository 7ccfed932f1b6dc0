"""Compile the n-node ring (d = 2, c = 1, T = 20): prints wall time, peak memory and graph size.

Aim (issue 3): n = 2000 compiles in <= 20 s and <= 2 GB.
Usage: python benchmarks/compile_ring.py [--nodes 2000]
"""

import argparse
import resource
import time
import tracemalloc

from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis import RunSettings, SynthesisProblem, ring, synthesize


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, default=2000)
    args = parser.parse_args()
    plant = ring(args.nodes)
    start = time.perf_counter()
    maps = synthesize(plant, SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=20),
                      RunSettings(lqr_reference=False))
    synth = time.perf_counter() - start
    tracemalloc.start()
    start = time.perf_counter()
    compiled = compile_maps(maps)
    wall = time.perf_counter() - start
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    g = compiled.graph
    print(f"ring n={args.nodes} d=2 c=1 T=20 (synthesis {synth:.1f} s, not counted)")
    print(f"compile wall time      {wall:8.2f} s   (aim <= 20 s)")
    print(f"compile peak memory    {peak / 2**30:8.3f} GB (traced allocations; aim <= 2 GB)")
    print(f"process max RSS        {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:8.3f} GB")
    print(f"blocks {g.n_blocks:,}  edges {g.n_edges:,}  IR arrays {g.nbytes() / 2**20:.1f} MiB")
    print(f"gains kept {compiled.gains_kept:,}  dropped {compiled.gains_dropped:,}  "
          f"realization error {compiled.realization_error:.2e}")


if __name__ == "__main__":
    main()
