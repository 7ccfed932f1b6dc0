"""Column-wise SLS synthesis: speed against the monolithic cvxpy/Clarabel solve, and linear scaling.

Ring plant, d = 2, c = 1, T = 20, Q = I, R_u = 1e-6 I (the paper's problem on larger rings).
Aims (issue): column-wise >= 50x faster than monolithic at n = 64; t(8192) / t(1024) <= 10.
Prints the costs too (normalized where the LQR reference is affordable, and H2 per node, which a
ring's translation invariance makes the same at every size), so a reader sees the runs are real.

"Column-wise" shares one solve among columns with identical local problems (exact); the lines
"every column solved on its own" switch that off, which is what a heterogeneous network costs.

Usage: python benchmarks/synthesis_scaling.py [--small 64] [--large 1024 8192] [--repeats 3] [--no-toolbox]
"""

import argparse
import os
import time

import numpy as np

from mesocircuit.synthesis import RunSettings, SynthesisProblem, ring, synthesize
from mesocircuit.synthesis.lqr import lqr_gain


PROBLEM = SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=20, state_weight=1.0, input_weight=1e-6)


def settings(**changes) -> RunSettings:
    # the LQR reference is computed once, outside the timed runs
    return RunSettings(**{"lqr_reference": False, **changes})


def best_of(repeats: int, run):
    """(fastest wall time, last result) over `repeats` runs after one untimed warm-up."""
    result = run()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - start)
    return min(times), result


def toolbox_style_seconds(plant, maps) -> tuple[float, float]:
    """The problem as the published SLS toolboxes pose it in cvxpy: full n x n matrix variables per
    step, the support as elementwise zero constraints. For context only; not the project's path."""
    import cvxpy as cp

    A, B = plant.dense_A(), plant.dense_B()
    n, m, T = A.shape[0], B.shape[1], maps.horizon
    start = time.perf_counter()
    R = [cp.Variable((n, n)) for _ in range(T)]   # R[k] is R(k + 1)
    M = [cp.Variable((m, n)) for _ in range(T)]
    cons = [R[0] == np.eye(n)]
    cons += [R[k + 1] == A @ R[k] + B @ M[k] for k in range(T - 1)]
    for k in range(T):
        cons.append(cp.multiply(1.0 - maps.support_R(k + 1).toarray(), R[k]) == 0)
        cons.append(cp.multiply(1.0 - maps.support_M(k + 1).toarray(), M[k]) == 0)
    ru = float(maps.problem.input_weight)
    cost = sum(cp.sum_squares(R[k]) + ru * cp.sum_squares(M[k]) for k in range(T))
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL)
    return time.perf_counter() - start, float(prob.value)


def max_difference(a, b) -> float:
    return max(float(np.abs((x - y).toarray()).max(initial=0.0)) for x, y in zip(a.R + a.M, b.R + b.M))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", type=int, default=64, help="ring size for the monolithic comparison")
    parser.add_argument("--large", type=int, nargs=2, default=[1024, 8192], help="two ring sizes for scaling")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per small case (best is shown)")
    parser.add_argument("--no-toolbox", action="store_true", help="skip the toolbox-style cvxpy reference")
    args = parser.parse_args()
    print(f"ring plants, d=2 c=1 T=20, Q=I, R_u=1e-6 I; {os.cpu_count()} CPU cores; times are wall clock")

    # ---- column-wise vs monolithic at the small size
    n = args.small
    plant = ring(n)
    _, X = lqr_gain(plant.dense_A(), plant.dense_B(), np.eye(n), 1e-6 * np.eye(plant.n_inputs))
    j_lqr = float(np.trace(X))
    t_col, col = best_of(args.repeats, lambda: synthesize(plant, PROBLEM, settings(solver="columnwise", n_jobs=1)))
    t_each, each = best_of(args.repeats, lambda: synthesize(plant, PROBLEM, settings(solver="columnwise", n_jobs=1,
                                                                                 share_identical=False)))
    t_mono, mono = best_of(args.repeats, lambda: synthesize(plant, PROBLEM, settings(solver="cvxpy")))
    print(f"\n[n={n}] column-wise (serial)     {t_col:8.3f} s   J/J_LQR = {col.h2_cost / j_lqr:.6f}"
          f"   H2 = {col.h2_cost:.6f}   ({col.notes[0]})")
    print(f"[n={n}] column-wise, every column solved on its own {t_each:8.3f} s   "
          f"max |d entry| vs shared = {max_difference(col, each):.1e}")
    print(f"[n={n}] monolithic (cvxpy)      {t_mono:8.3f} s   J/J_LQR = {mono.h2_cost / j_lqr:.6f}"
          f"   H2 = {mono.h2_cost:.6f}")
    print(f"[n={n}] speed-up column-wise / monolithic: {t_mono / t_col:6.1f}x   (aim >= 50x)")
    print(f"[n={n}] agreement: |dJ|/J = {abs(col.h2_cost - mono.h2_cost) / mono.h2_cost:.1e}, "
          f"max |d entry| = {max_difference(col, mono):.1e}")
    if not args.no_toolbox:
        t_tool, j_tool = toolbox_style_seconds(plant, col)
        print(f"[n={n}] toolbox-style cvxpy (full matrix variables, as the published toolboxes pose it) "
              f"{t_tool:8.3f} s   H2 = {j_tool:.6f}")
        print(f"[n={n}] speed-up column-wise / toolbox-style: {t_tool / t_col:6.1f}x "
              f"(every column solved: {t_tool / t_each:6.1f}x)")

    # ---- linear scaling of the column-wise solver (same settings at both sizes)
    times, times_each = {}, {}
    for size in args.large:
        big = ring(size)
        start = time.perf_counter()
        maps = synthesize(big, PROBLEM, settings(n_jobs=1))
        times[size] = time.perf_counter() - start
        start = time.perf_counter()
        synthesize(big, PROBLEM, settings(n_jobs=1, share_identical=False))
        times_each[size] = time.perf_counter() - start
        print(f"\n[n={size}] column-wise (serial)   {times[size]:8.2f} s   H2 = {maps.h2_cost:.6f}   "
              f"H2 per node = {maps.h2_cost / size:.10f}   max feasibility residual "
              f"{maps.feasibility_residual.max():.1e}")
        print(f"[n={size}] every column solved on its own {times_each[size]:8.2f} s")
    small_per_node = col.h2_cost / n
    lo, hi = args.large
    print(f"\nscaling t({hi}) / t({lo}) = {times[hi] / times[lo]:.2f} for {hi / lo:.0f}x the nodes   "
          f"(aim <= 10, i.e. linear); every column solved: {times_each[hi] / times_each[lo]:.2f}")
    print(f"H2 per node at n={n}: {small_per_node:.10f} (a ring's columns are translates of each other, so "
          f"this matches the large runs)")
    start = time.perf_counter()
    maps = synthesize(ring(hi), PROBLEM, settings(n_jobs=-1, share_identical=False))
    print(f"[n={hi}] every column solved, all cores ({maps.backend}) {time.perf_counter() - start:8.2f} s")
    print(f"(J/J_LQR is not shown for n >= {lo}: the dense DARE for the reference is O(n^3); synthesize "
          f"skips it automatically above 1100 states)")


if __name__ == "__main__":
    main()
