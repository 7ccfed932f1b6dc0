"""Start-up cost: wall and CPU time of `mesocircuit --help`, of the quiet paper-ring compile and of
`mesocircuit check` on its graph JSON, next to a bare `python -c "import numpy"`, all measured in this
one run (best and median of --repeat runs).

    python benchmarks/startup.py [--repeat 5]

Each command runs as a fresh process, as a user runs it (the `mesocircuit` script beside this
Python, else `python -m mesocircuit.cli`). Wall clock: on a loaded machine every row grows, so
compare the rows of one run with each other, not with another run's.

Bytecode: a user's installed package has its .pyc files. Where PYTHONDONTWRITEBYTECODE is set (as in
some sandboxes) and the tree has no __pycache__, every run would compile the package's ~80 modules
again (about 0.3 s, a third of the compile row), so the commands run with a bytecode cache under a
temporary PYTHONPYCACHEPREFIX, warmed by one untimed run of each.

Measured (issue 32 section 2, 2-core machine shared with other sessions, load average 5-6; best of 9
runs; before and after run twice each, alternately, in one session; CPU is steadier than wall there):
before (main at 325b0ea, networkx on the compile path): numpy 0.133-0.145 s wall, 0.091-0.094 s CPU;
compile 0.709-0.783 s wall (4.9-5.9 x numpy), 0.501-0.505 s CPU (5.4-5.5 x); check 0.395-0.399 s CPU
(4.2-4.4 x). After (the ring's topology as an edge array, scipy.linalg loaded where used): numpy
0.124-0.147 s wall, 0.098 s CPU; compile 0.632-0.663 s wall (4.5-5.1 x), 0.415-0.425 s CPU (4.25-4.3 x);
check 0.245-0.249 s CPU (2.5 x). `--help` is unchanged (0.043 s CPU).

What the compile still imports, in one process (min of 9): numpy 95 ms, then scipy.sparse 111 ms
(scipy's array-API layer clones numpy and so loads numpy.f2py, numpy.testing, ...), scipy.linalg 61 ms
(the column-wise KKT's LAPACK sysv, the DARE; most of it scipy parsing its own docstrings at import),
csgraph 14 ms (health's strongly connected components; it loads scipy.sparse.linalg); networkx (79 ms)
no longer loads. mesocircuit's own 115 modules are about 40 ms, the compile's own work (synthesis,
compile, analysis, health, implemented H2) about 0.1 s of CPU. `python -c "import numpy, scipy.sparse,
scipy.linalg, scipy.sparse.csgraph"` alone is 2.8 x `import numpy` (CPU), so the 3 x target leaves
about 0.02 s for everything of mesocircuit's.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time


def _mesocircuit() -> list[str]:
    script = os.path.join(os.path.dirname(sys.executable), "mesocircuit")
    return [script] if os.path.isfile(script) else [sys.executable, "-m", "mesocircuit.cli"]


def _time(cmd: list[str], repeat: int, env: dict) -> list[tuple[float, float]]:
    """(wall, CPU) seconds of each run; CPU is the child's user + system time, which a loaded machine
    inflates far less than the wall clock."""
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)  # warm-up
    times = []
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        times.append((wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime))
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs of each command (default 5)")
    args = ap.parse_args()
    from mesocircuit.examples import example_path

    spec = str(example_path("paper_ring.toml"))
    with tempfile.TemporaryDirectory(prefix="mesocircuit-pycache-") as cache:
        graph = os.path.join(cache, "paper_ring.json")
        rows = [
            ('python -c "import numpy"', [sys.executable, "-c", "import numpy"]),
            ("mesocircuit --help", [*_mesocircuit(), "--help"]),
            ("mesocircuit compile paper_ring.toml --quiet", [*_mesocircuit(), "compile", spec, "--quiet"]),
            ("mesocircuit check paper_ring.json", [*_mesocircuit(), "check", graph]),
        ]
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = cache
        subprocess.run([*_mesocircuit(), "compile", spec, "--quiet", "--graph-json", graph], check=True,
                       stdout=subprocess.DEVNULL, env=env)
        results = {label: _time(cmd, args.repeat, env) for label, cmd in rows}
    base = min(w for w, _ in results[rows[0][0]])
    base_cpu = min(c for _, c in results[rows[0][0]])
    print(f"start-up, {args.repeat} runs each, {os.cpu_count()} CPUs (wall clock: best / median; CPU: best)")
    print(f"  {'command':<46}{'best s':>8}{'median s':>10}{'best / numpy':>14}{'CPU s':>8}{'CPU / numpy':>13}")
    for label, times in results.items():
        wall, cpu = [w for w, _ in times], [c for _, c in times]
        print(f"  {label:<46}{min(wall):>8.3f}{statistics.median(wall):>10.3f}{min(wall) / base:>14.2f}"
              f"{min(cpu):>8.3f}{min(cpu) / base_cpu:>13.2f}")


if __name__ == "__main__":
    main()
