"""Start-up cost: wall time of `mesocircuit --help` and of the quiet paper-ring compile, next to a
bare `python -c "import numpy"`, all measured in this one run (best and median of --repeat runs).

    python benchmarks/startup.py [--repeat 5]

Each command runs as a fresh process, as a user runs it (the `mesocircuit` script beside this
Python, else `python -m mesocircuit.cli`). Wall clock: on a loaded machine every row grows, so
compare the rows of one run with each other, not with another run's.

Bytecode: a user's installed package has its .pyc files. Where PYTHONDONTWRITEBYTECODE is set (as in
some sandboxes) and the tree has no __pycache__, every run would compile the package's ~80 modules
again (about 0.3 s, a third of the compile row), so the commands run with a bytecode cache under a
temporary PYTHONPYCACHEPREFIX, warmed by one untimed run of each.

Measured (issue 32, 2-core machine shared by 8 sessions, load average 7-12; medians of 9-21 runs):
numpy 0.11-0.18 s; compile 5.1-6.2 x numpy (5.6-7.6 x with the bytecode recompiled every run). The
third-party imports the compile needs are most of it: in one process, numpy 134 ms, then scipy.sparse
155 ms (scipy's array-API layer clones numpy and so loads numpy.f2py, numpy.testing, numpy.ma, ...),
networkx 127 ms (the plant's topology), scipy.linalg 91 ms (the column-wise KKT's LAPACK sysv, the
DARE), csgraph + scipy.sparse.linalg 23 ms (health); `python -c "import numpy, scipy.sparse, networkx,
scipy.linalg"` alone is 3.3-4.0 x `import numpy`, above the 3 x target before any mesocircuit code.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time


def _mesocircuit() -> list[str]:
    script = os.path.join(os.path.dirname(sys.executable), "mesocircuit")
    return [script] if os.path.isfile(script) else [sys.executable, "-m", "mesocircuit.cli"]


def _time(cmd: list[str], repeat: int, env: dict) -> list[float]:
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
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
    with tempfile.TemporaryDirectory(prefix="mesocircuit-pycache-") as cache:
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = cache
        results = {label: _time(cmd, args.repeat, env) for label, cmd in rows}
    base = min(results[rows[0][0]])
    print(f"start-up, {args.repeat} runs each, {os.cpu_count()} CPUs (wall clock; best / median)")
    print(f"  {'command':<46}{'best s':>8}{'median s':>10}{'best / numpy':>14}")
    for label, times in results.items():
        print(f"  {label:<46}{min(times):>8.3f}{statistics.median(times):>10.3f}{min(times) / base:>14.2f}")


if __name__ == "__main__":
    main()
