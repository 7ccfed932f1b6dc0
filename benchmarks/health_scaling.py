"""Compile-and-report wall time with the implementation's health computed at every size (issue 12).

The paper-ring family (ring, A = (1.8/3)(I + adjacency), every other node actuated, d = 2, c = 1,
T = 20, truncated) at n = 128, 1024 and 10^4, and the fully actuated FIR ring (T = 10, R_u = I) at
n = 32 and 128. Each row is what `mesocircuit compile` does (synthesis, compile, analysis with the
realization check, health, the printed report), timed in this process; the health column is the
health pass alone, and its method says how rho was found (dense, strongly connected blocks, or the
bracket from ||Delta_T^k||^(1/k)).

Aim: n = 1024 within 5 s, n = 10^4 within 30 s on 2 cores (time linear in n).
Usage: python benchmarks/health_scaling.py [--sizes 128,1024,10000] [--fir-sizes 32,128]
"""

import argparse
import time

from mesocircuit.analysis.health import numerical_health
from mesocircuit.cli import format_report
from mesocircuit.pipeline import run
from mesocircuit.spec import spec_from_options


def _row(label: str, spec) -> None:
    start = time.perf_counter()
    result = run(spec)
    format_report(result)
    total = time.perf_counter() - start
    t = time.perf_counter()
    health = numerical_health(result.compiled.graph, result.compiled.maps)
    spent = time.perf_counter() - t
    verdict = {True: "stable", False: "UNSTABLE", None: "undecided"}[health.stable]
    print(f"{label:<34}{total:9.2f} s {spent:9.3f} s   rho = {health.spectral_radius:.6f} ({verdict}; "
          f"bracket [{health.bounds[0]:.6f}, {health.bounds[1]:.6f}])")
    print(f"{'':<34}method: {health.note}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="128,1024,10000", help="paper-ring sizes")
    parser.add_argument("--fir-sizes", default="32,128", help="fully actuated FIR ring sizes")
    args = parser.parse_args()
    print(f"{'design':<34}{'compile+report':>11} {'health':>11}")
    for n in (int(v) for v in args.sizes.split(",") if v):
        spec = spec_from_options(kind="ring", nodes=n, spectral_radius=1.8, actuated="even", method="sls",
                                 locality=2, comm_speed=1, act_delay=0, horizon=20, fir=False, quiet=True)
        _row(f"paper ring n = {n}", spec)
    for n in (int(v) for v in args.fir_sizes.split(",") if v):
        spec = spec_from_options(kind="ring", nodes=n, spectral_radius=1.8, actuated="all", method="sls",
                                 locality=2, comm_speed=1, act_delay=0, horizon=10, fir=True, input_weight=1.0,
                                 quiet=True)
        _row(f"FIR ring (all actuated) n = {n}", spec)


if __name__ == "__main__":
    main()
