"""Compile-and-report wall time with the implementation's health computed at every size (issue 12).

The paper-ring family (ring, A = (1.8/3)(I + adjacency), every other node actuated, d = 2, c = 1,
T = 20, truncated) at n = 128, 1024 and 10^4, and the fully actuated FIR ring (T = 10, R_u = I) at
n = 32 and 128. Each row is what `mesocircuit compile` does (synthesis, compile, analysis with the
realization check, health, the printed report), timed in this process; the health column is the
health pass alone, and its method says how rho was found (dense, strongly connected blocks, or the
bracket from ||Delta_T^k||^(1/k)).

Aim: n = 1024 within 5 s, n = 10^4 within 30 s on 2 cores (time linear in n).

Issue 23 adds the implemented loops that keep many D_k: the output-feedback ring (every node sensed,
sigma_v = 0.1, d = 2, T = 20; its loop over s = [x; beta]) and the wires realization of the paper ring, at
n = 64, 10^3 and 10^4 (`--outfb-sizes`, `--wires-sizes`). Their companions (2nT and nT cells) are far above
the dense limit; the ring's node translation makes them exact through Fourier modes (linalg/fourier_modes.py),
and the health column then says "exact". Measured on this 2-core machine (shared), health pass alone:
outfb 0.29 s / 4.1 s / 38 s (radius 0.671811 at each size, exact; before: 1.3638 "undecided" at 64),
wires 2.4 s (dense companion, 1280 cells) / 0.58 s / 5.1 s (radius 0.600000, exact; before: the bracket
[0, 0.6132] at 10^3). The outfb time is 2501 dense 80 x 80 complex eigenvalue problems at 10^4 (linear in n).
Usage: python benchmarks/health_scaling.py [--sizes 128,1024,10000] [--fir-sizes 32,128]
       [--outfb-sizes 64,1000,10000] [--wires-sizes 64,1000,10000]
"""

import argparse
import time

from mesocircuit.analysis.health import numerical_health
from mesocircuit.cli_report import format_report
from mesocircuit.pipeline import run
from mesocircuit.spec import spec_from_options


def _row(label: str, spec, output_feedback: bool = False) -> None:
    start = time.perf_counter()
    if output_feedback:   # synthesis, compile, the output-feedback passes and the report text
        result = run(spec.with_overrides(feedback="output", sensed="all", measurement_noise=0.1))
    else:
        result = run(spec)
        format_report(result)
    total = time.perf_counter() - start
    t = time.perf_counter()
    health = numerical_health(result.compiled.graph, None if output_feedback else result.compiled.maps)
    spent = time.perf_counter() - t
    verdict = {True: "stable", False: "UNSTABLE", None: "undecided"}[health.stable]
    exact = "exact" if health.exact else "not exact"
    print(f"{label:<34}{total:9.2f} s {spent:9.3f} s   rho = {health.spectral_radius:.6f} ({verdict}, {exact}; "
          f"bracket [{health.bounds[0]:.6f}, {health.bounds[1]:.6f}])", flush=True)
    print(f"{'':<34}method: {health.note}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="128,1024,10000", help="paper-ring sizes")
    parser.add_argument("--fir-sizes", default="32,128", help="fully actuated FIR ring sizes")
    parser.add_argument("--outfb-sizes", default="64,1000,10000", help="output-feedback ring sizes (all sensed)")
    parser.add_argument("--wires-sizes", default="64,1000,10000", help="paper ring, wires realization, sizes")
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
    for n in (int(v) for v in args.outfb_sizes.split(",") if v):
        spec = spec_from_options(kind="ring", nodes=n, spectral_radius=1.8, actuated="even", method="sls",
                                 locality=2, comm_speed=1, act_delay=0, horizon=20, fir=False, quiet=True)
        _row(f"output-feedback ring n = {n}", spec, output_feedback=True)
    for n in (int(v) for v in args.wires_sizes.split(",") if v):
        spec = spec_from_options(kind="ring", nodes=n, spectral_radius=1.8, actuated="even", method="sls",
                                 locality=2, comm_speed=1, act_delay=0, horizon=20, fir=False, realization="wires",
                                 quiet=True)
        _row(f"paper ring, wires n = {n}", spec)


if __name__ == "__main__":
    main()
