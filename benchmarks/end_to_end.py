"""End to end on a large ring: synthesize (SLS, d = 2, c = 1, T = 20), compile, analyse and report;
prints the wall time of each stage and the peak memory.

Aim (issue 5): --nodes 10000 within the machine's 24 GB, under 2 minutes on 2 cores.
Usage: python benchmarks/end_to_end.py [--nodes 10000] [--jobs -1]
"""

import argparse
import resource
import time

from mesocircuit.analysis import analyze
from mesocircuit.analysis.health import numerical_health
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.realizations.size import check_size
from mesocircuit.synthesis import RunSettings, SynthesisProblem, ring, synthesize


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, default=10000)
    parser.add_argument("--jobs", type=int, default=-1)
    parser.add_argument("--horizon", type=int, default=20)
    parser.add_argument("--random-weights", action="store_true",
                        help="heterogeneous ring (ring(n, jitter=0.1, seed=0)): every weight perturbed, so no two columns share a "
                             "local problem and every column is solved on its own")
    args = parser.parse_args()
    stages = {}
    t0 = time.perf_counter()
    plant = ring(args.nodes)
    if args.random_weights:  # every entry of A perturbed by up to 10 % (seeded): no two columns alike
        plant = ring(args.nodes, jitter=0.1, seed=0)
    problem = SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=args.horizon)
    settings = RunSettings(n_jobs=args.jobs, quiet=False)
    estimate = check_size(plant, problem, settings=settings)
    stages["plant + size check"] = time.perf_counter() - t0

    t = time.perf_counter()
    maps = synthesize(plant, problem, settings)
    stages["synthesis"] = time.perf_counter() - t
    t = time.perf_counter()
    compiled = compile_maps(maps)
    stages["compile"] = time.perf_counter() - t
    t = time.perf_counter()
    report = analyze(compiled.graph, compiled.maps)
    stages["analysis (incl. realization check)"] = time.perf_counter() - t
    t = time.perf_counter()
    health = numerical_health(compiled.graph, compiled.maps)
    data = report.to_dict()
    stages["health + report"] = time.perf_counter() - t
    total = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20

    g = compiled.graph
    print(f"{plant.name}: n={args.nodes}, SLS d=2 c=1 T={args.horizon}, solver {maps.solver} ({maps.backend}); "
          f"{maps.notes[0]}")
    print(f"size estimate: {estimate.describe()}")
    for name, secs in stages.items():
        print(f"  {name:<38}{secs:8.2f} s")
    print(f"  {'total wall time':<38}{total:8.2f} s   (aim < 120 s)")
    print(f"  peak memory (max RSS of this process) {peak:.2f} GB   (limit 24 GB; joblib workers hold one "
          f"column context each)")
    print(f"H2 cost {maps.h2_cost:.6g}  (per node {maps.h2_cost / args.nodes:.6f}); LQR reference: "
          f"{'skipped (dense DARE)' if maps.lqr_cost is None else f'{maps.lqr_cost:.6g}'}")
    print(f"feasibility residual {maps.feasibility_residual.max():.2e}, truncation |Delta| {maps.residual_norm:.2e}")
    print(f"graph: {g.n_blocks:,} blocks, {g.n_edges:,} edges, {g.nbytes() / 2**20:.0f} MiB of IR arrays")
    pw = data["pathways"]
    print(f"pathways allowed {pw['allowed']}, realized {pw['realized']}")
    print(f"memory total {data['memory']['total']:,}; causality ok = {data['causality']['ok']}; "
          f"realization max error {data['realization']['max_error']}")
    print(f"implementation spectral radius: {health.spectral_radius} ({health.note})")


if __name__ == "__main__":
    main()
