"""Scale x10 (issue 16): wall time and peak RSS of the end-to-end CLI (`mesocircuit compile`, SLS,
d = 2, c = 1, T = 20) for jittered rings and grids, the normalized cost of homogeneous rings, and
the per-column solve time before/after batching.

Aims: jittered ring 10^5 within 2 minutes and under 16 GB, t(10^5) / t(10^4) <= 11; batching >= 5x.
Every CLI run is a fresh process; its peak RSS is that of its whole process tree (joblib workers
included), sampled every 50 ms; a run that exceeds --timeout is reported as such. Grids are fully actuated: with every other node actuated a grid is infeasible at d = 2.

Usage: python benchmarks/scale.py [--rings 10000 100000] [--grids 100 316] [--homogeneous 10000 100000]
                                  [--jittered-reference 1000] [--tori 8 100] [--columns 10000] [--timeout 900]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

COMMON = ["--locality", "2", "--comm-speed", "1", "--horizon", "20", "--quiet"]


def _tree_rss(pid: int) -> int:
    """Resident bytes of a process and all its descendants (joblib workers included), from /proc."""
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/statm") as fh:
                total += int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as fh:
                    todo += [int(c) for c in fh.read().split()]
        except (OSError, ValueError):
            continue
    return total


def cli_run(flags, timeout):
    """(exit code, wall seconds, peak RSS in GB of the whole process tree - the CLI and its worker
    processes together, sampled every 50 ms - and the report dict or None) of one `mesocircuit compile`."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "report.json")
        cmd = [sys.executable, "-m", "mesocircuit.cli", "compile", *flags, *COMMON, "--json", out]
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        peak = 0
        while proc.poll() is None:
            peak = max(peak, _tree_rss(proc.pid))
            if time.perf_counter() - start > timeout:
                proc.kill()
                proc.wait()
                return None, timeout, None, None
            time.sleep(0.05)
        wall = time.perf_counter() - start
        report = json.load(open(out)) if os.path.exists(out) else None
        return proc.returncode, wall, peak / 2**30, report


def show(label, result):
    rc, wall, rss, report = result
    if rc is None:
        print(f"  {label:<34} did not finish within {wall:.0f} s")
        return
    cost = report["cost"] if report else {}
    norm = cost.get("normalized")
    print(f"  {label:<34} exit {rc}  {wall:8.1f} s  peak RSS {rss:6.2f} GiB  normalized cost "
          f"{'n/a' if norm is None else f'{norm:.6f}'}  (J_LQR: {cost.get('lqr_method') or 'skipped'})")


def per_column_times(n, sample):
    """Seconds per column: the per-column KKT path on `sample` columns, the batched path on all n."""
    from mesocircuit.synthesis import SynthesisProblem, ring
    from mesocircuit.synthesis.batched import batched_context, plan_batches, solve_batch, solve_columns_one_by_one
    from mesocircuit.synthesis.columns import ColumnContext
    from mesocircuit.synthesis.hops import hop_table, hops_within
    from mesocircuit.synthesis.weights import weight_matrices

    plant = ring(n, jitter=0.1, seed=0)
    problem = SynthesisProblem(locality=2, comm_speed=1, horizon=20)
    Q, Ru = weight_matrices(plant, problem)
    radius = problem.radius(np.arange(problem.T + 1))
    wide = hop_table(plant.topology, radius.max() + 1)
    ctx = ColumnContext.build(plant, problem, hops_within(wide, radius.max()), Q, Ru)
    cols = np.linspace(0, n - 1, sample).astype(np.int64)
    start = time.perf_counter()
    solve_columns_one_by_one(ctx, cols)
    before = (time.perf_counter() - start) / sample
    batched = batched_context(ctx, plant, wide)
    start = time.perf_counter()
    for batch in plan_batches(batched.layout, np.arange(n), problem.T):
        solve_batch(batched, batched.layout, batch)
    after = (time.perf_counter() - start) / n
    return before, after


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rings", type=int, nargs="*", default=[10000, 100000])
    parser.add_argument("--grids", type=int, nargs="*", default=[100, 316])
    parser.add_argument("--homogeneous", type=int, nargs="*", default=[10000, 100000])
    parser.add_argument("--jittered-reference", type=int, nargs="*", default=[1000],
                        help="jittered rings small enough for the dense LQR reference (limit 1100 states)")
    parser.add_argument("--tori", type=int, nargs="*", default=[8, 100])
    parser.add_argument("--columns", type=int, default=10000, help="ring size for the per-column timing")
    parser.add_argument("--sample", type=int, default=500, help="columns timed on the per-column path")
    parser.add_argument("--timeout", type=float, default=900)
    args = parser.parse_args()
    print(f"{os.cpu_count()} CPU cores; SLS d=2 c=1 T=20; jitter 0.1, seed 0; times are wall clock")

    if args.columns:
        before, after = per_column_times(args.columns, args.sample)
        print(f"\nper-column solve, jittered ring n={args.columns}: per-column KKT {before * 1e3:.3f} ms/column "
              f"({args.sample} columns), batched {after * 1e3:.3f} ms/column (all {args.columns}): "
              f"{before / after:.1f}x faster   (aim >= 5x)")

    print("\nend-to-end CLI (mesocircuit compile --json), one process each:")
    walls = {}
    for n in args.rings:
        result = cli_run(["--plant", "ring", "--nodes", str(n), "--jitter", "0.1", "--seed", "0"], args.timeout)
        show(f"jittered ring n={n}", result)
        walls[n] = result[1] if result[0] == 0 else None
    if len(args.rings) == 2 and all(walls.values()):
        lo, hi = args.rings
        print(f"  ratio t({hi}) / t({lo}) = {walls[hi] / walls[lo]:.2f} for {hi / lo:.0f}x the nodes   (aim <= 11)")
    for side in args.grids:
        show(f"jittered grid {side}x{side} (all actuated)",
             cli_run(["--plant", "grid", "--rows", str(side), "--actuated", "all", "--jitter", "0.1", "--seed", "0"],
                     args.timeout))
    for n in args.homogeneous:
        show(f"homogeneous ring n={n}", cli_run(["--plant", "ring", "--nodes", str(n)], args.timeout))
    show("homogeneous ring n=8 (the paper's)", cli_run(["--plant", "ring", "--nodes", "8"], args.timeout))
    for n in args.jittered_reference:
        show(f"jittered ring n={n} (dense J_LQR)",
             cli_run(["--plant", "ring", "--nodes", str(n), "--jitter", "0.1", "--seed", "0"], args.timeout))
    # a homogeneous torus: translation invariant in 2-D, so its normalized cost is the small torus's
    # (input weight 1: with the default 1e-6 a fully actuated torus is deadbeat and every size gives 1.0)
    for side in args.tori:
        show(f"homogeneous torus {side}x{side}, R_u = 1",
             cli_run(["--plant", "grid", "--rows", str(side), "--periodic", "--actuated", "all",
                      "--input-weight", "1"], args.timeout))


if __name__ == "__main__":
    main()
