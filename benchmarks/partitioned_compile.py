"""The partitioned compile (mesocircuit/partition/) on the paper-ring family: wall time and the peak
RSS of every process (scheduler, each worker, the client; resource.getrusage in each, through
client.run / run_on_scheduler), at the sizes given.

    PYTHONPATH=. python benchmarks/partitioned_compile.py --nodes 10000 100000 --partitions 16 --workers 2

--torus: the sizes are sides of the homogeneous torus (all actuated, input weight 1; the 316 x 316 one is the
10^5-node case a single process cannot hold). --jitter J: the jittered ring (one local problem per column); --scheduler ADDR: an existing cluster
(the figures are then that cluster's processes). --whole: also time the one-process compile + passes
at each size for comparison (its peak RSS is this client's, measured in a child process)."""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _whole(nodes: int, jitter: float) -> dict:
    code = f"""
import time, json, resource
from mesocircuit.synthesis.families import ring
from mesocircuit.synthesis.problem import SynthesisProblem
from mesocircuit.synthesis import synthesize
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.analysis import classify_edges, count_pathways, memory, check_causality
t = time.perf_counter()
plant = ring({nodes}, jitter={jitter}, seed=1)
maps = synthesize(plant, SynthesisProblem(locality=2, comm_speed=1.0, horizon=20))
g = compile_maps(maps).graph
classify_edges(g, check=False); pw = count_pathways(g, maps); memory(g); check_causality(g)
print(json.dumps(dict(wall_s=time.perf_counter() - t, peak_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      realized=pw.realized, normalized=maps.normalized_cost)))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--partitions", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--memory-limit", default="6GiB")
    ap.add_argument("--jitter", type=float, default=0.0)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--whole", action="store_true")
    ap.add_argument("--torus", action="store_true",
                    help="--nodes are sides: the homogeneous side x side torus, all nodes actuated, input weight 1")
    ap.add_argument("--graph-dir", default=None, help="also write the sharded graph folder here (DIR-<nodes>)")
    args = ap.parse_args(argv)

    from dask.distributed import Client, LocalCluster

    from mesocircuit.partition.run import partitioned_compile
    from mesocircuit.synthesis.families import grid, ring
    from mesocircuit.synthesis.problem import SynthesisProblem

    problem = SynthesisProblem(locality=2, comm_speed=1.0, horizon=20, input_weight=1.0 if args.torus else 1e-6)
    rows = []
    for n in args.nodes:
        # a fresh cluster per size, so each size's peak RSS is its own
        t0 = time.perf_counter()
        cluster = None
        if args.scheduler:
            client = Client(args.scheduler, set_as_default=False)
        else:
            cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                                   memory_limit=args.memory_limit, dashboard_address=":0")
            client = Client(cluster, set_as_default=False)
        try:
            start = time.perf_counter()
            plant = (grid(n, n, actuated="all", periodic=True, jitter=args.jitter, seed=1) if args.torus
                     else ring(n, jitter=args.jitter, seed=1))
            gdir = None if args.graph_dir is None else f"{args.graph_dir}-{n}"
            res = partitioned_compile(plant, problem, args.partitions, client=client, graph_dir=gdir)
            wall = time.perf_counter() - start
            workers = client.run(peak_rss_mib)
            scheduler = client.run_on_scheduler(peak_rss_mib)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        row = {"nodes": plant.n_nodes, **({"torus": f"{n}x{n}"} if args.torus else {}), "partitions": args.partitions, "workers": args.workers, "jitter": args.jitter,
               "wall_s": round(wall, 2), "cluster_start_s": round(start - t0, 2),
               "peak_rss_mib": {"client": round(peak_rss_mib(), 1), "scheduler": round(scheduler, 1),
                                **{f"worker {i}": round(v, 1) for i, v in enumerate(workers.values())}},
               "realized": res.counts["realized"], "normalized_cost": res.normalized_cost,
               "blocks": res.counts["blocks"]}
        if gdir is not None:
            import os

            from mesocircuit.partition.shards import check_graph_dir

            t = time.perf_counter()
            check_graph_dir(gdir)
            row["check_s"] = round(time.perf_counter() - t, 2)
            row["graph_dir_mib"] = round(sum(os.path.getsize(os.path.join(gdir, f)) for f in os.listdir(gdir)) / 2**20, 1)
        if args.whole:
            row["whole"] = _whole(n, args.jitter)
        rows.append(row)
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
