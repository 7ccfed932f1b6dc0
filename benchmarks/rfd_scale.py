"""RFD at scale on the paper's ring family: n-node rings (a = 1.8, d = 2, c = 1, T = 20, truncated), the paper's
actuation (every even node) and every node actuated with a 20 % jitter (no two actuators alike). Prints, per
size: one plain H2 synthesis, the rfd run (reweighted column-wise solves: iterations, seconds, kept
actuators, both costs) and, up to --exact-max states, cvxpy/Clarabel's exact group lasso (objective and kept
actuators against the reweighted solves').

Usage: python benchmarks/rfd_scale.py [--sizes 100,1000] [--rfd 30] [--locality 2] [--exact-max 100]
"""

import argparse
import time

from mesocircuit.synthesis import RunSettings, SynthesisProblem, ring, synthesize


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100,1000")
    parser.add_argument("--rfd", type=float, default=30.0, help="lambda (default 30)")
    parser.add_argument("--exact-max", type=int, default=100, help="largest ring checked against cvxpy")
    parser.add_argument("--locality", type=int, default=2, help="d (default 2, the paper's)")
    args = parser.parse_args()
    problem = SynthesisProblem(horizon=20, locality=args.locality, comm_speed=1, act_delay=0)
    print(f"rfd lambda = {args.rfd:g} on rings with d = {args.locality}, c = 1, T = 20 (truncated), R_u = 1e-6")
    for n in (int(s) for s in args.sizes.split(",")):
        for actuated, jitter in (("even", 0.0), ("all", 0.2)):
            plant = ring(n, actuated=actuated, jitter=jitter, seed=1)
            settings = RunSettings(lqr_reference=n <= 1100)
            t0 = time.perf_counter()
            plain = synthesize(plant, problem, settings)
            t_plain = time.perf_counter() - t0
            t0 = time.perf_counter()
            maps = synthesize(plant, problem.replace(rfd=args.rfd), settings)
            t_rfd = time.perf_counter() - t0
            r = maps.rfd
            normal = "-" if r.final_normalized is None else f"{r.final_normalized:.4f}"
            print(f"n = {n:5d} actuated {actuated:<4} jitter {jitter:<3g}: plain H2 {plain.h2_cost:.6g} in {t_plain:.2f} s;"
                  f" rfd {r.iterations} iterations in {t_rfd:.2f} s ({t_rfd / t_plain:.1f} x), keeps {r.kept.size} of "
                  f"{plant.n_inputs}, penalized H2 {r.penalized_h2:.6g}, final H2 {r.final_h2:.6g} (normalized "
                  f"{normal}), converged {r.converged}")
            if n <= args.exact_max:
                t0 = time.perf_counter()
                exact = synthesize(plant, problem.replace(rfd=args.rfd), settings.replace(solver="cvxpy")).rfd
                t_exact = time.perf_counter() - t0
                gap = abs(r.objective - exact.objective) / abs(exact.objective)
                print(f"          cvxpy/Clarabel group lasso in {t_exact:.2f} s: objective relative gap {gap:.1e}, "
                      f"same kept actuators {r.kept.tolist() == exact.kept.tolist()}")


if __name__ == "__main__":
    main()
