"""Start-up cost: wall time of `mesocircuit --help` and of the quiet paper-ring compile, next to a
bare `python -c "import numpy"`, all measured in this one run (best and median of --repeat runs).

    python benchmarks/startup.py [--repeat 5]

Each command runs as a fresh process, as a user runs it (the `mesocircuit` script beside this
Python, else `python -m mesocircuit.cli`). Wall clock: on a loaded machine every row grows, so
compare the rows of one run with each other, not with another run's.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time


def _mesocircuit() -> list[str]:
    script = os.path.join(os.path.dirname(sys.executable), "mesocircuit")
    return [script] if os.path.isfile(script) else [sys.executable, "-m", "mesocircuit.cli"]


def _time(cmd: list[str], repeat: int) -> list[float]:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs of each command (default 5)")
    args = ap.parse_args()
    from mesocircuit.examples import example_path

    spec = str(example_path("paper_ring.toml"))
    rows = [
        ('python -c "import numpy"', [sys.executable, "-c", "import numpy"]),
        ("mesocircuit --help", [*_mesocircuit(), "--help"]),
        ("mesocircuit compile paper_ring.toml --quiet", [*_mesocircuit(), "compile", spec, "--quiet"]),
    ]
    results = {label: _time(cmd, args.repeat) for label, cmd in rows}
    base = min(results[rows[0][0]])
    print(f"start-up, {args.repeat} runs each, {os.cpu_count()} CPUs (wall clock; best / median)")
    print(f"  {'command':<46}{'best s':>8}{'median s':>10}{'best / numpy':>14}")
    for label, times in results.items():
        print(f"  {label:<46}{min(times):>8.3f}{statistics.median(times):>10.3f}{min(times) / base:>14.2f}")


if __name__ == "__main__":
    main()
