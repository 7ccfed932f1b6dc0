"""RFD's penalized stage at scale: solver auto (the default) beside solver cvxpy (the exact group lasso) on rings of
the paper's family (a = 1.8, c = 1, T = 20, truncated, R_u = 1e-6) with the paper's actuation (every even node) or
every node actuated with a 20 % jitter (no two actuators alike), with and without locality. Per case it times,
each in a fresh process on the same machine state, one after another: solver auto of a baseline revision
(--baseline REV: `git archive` of that revision, run from a temporary folder), solver auto now, solver columnwise
now (the reweighted solves alone, with their profile: iterations, seconds per iteration, setups built, i.e. active
sets met, each one a miss of the reused setup) and, up to --exact-max states, solver cvxpy now; and prints the
ratio auto / cvxpy (issue 32's target: at most 1.2 everywhere), the objectives' relative gap and whether the kept
actuators agree. Timings are whole rfd syntheses (the lambda = 0 design, the penalized stage and the re-solve)
measured while other jobs may share the cores: auto and cvxpy run --repeat times each, alternating, and the
fastest of each is kept. The table is also written to benchmarks/results/rfd_scale.txt
(--out).

Usage: python benchmarks/rfd_scale.py [--cases all|NAME,...] [--baseline REV] [--exact-max 1000] [--repeat 2]
       [--out FILE]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# name: (nodes, actuated, jitter, locality (None: none), lambda)
CASES = {
    "ring20-central": (20, "all", 0.2, None, 20.0),     # issue 32's case: synthesis 23.4 s against 4.4 s (cvxpy)
    "ring20-central-even": (20, "even", 0.0, None, 20.0),
    "ring20-d2": (20, "all", 0.2, 2, 20.0),
    "ring20-d3-l300": (20, "all", 0.2, 3, 300.0),
    "ring100-d2-even": (100, "even", 0.0, 2, 30.0),
    "ring100-d2": (100, "all", 0.2, 2, 30.0),
    "ring100-d3-l300": (100, "all", 0.2, 3, 300.0),     # actuators leave: 119 reweighted iterations
    "ring300-d2": (300, "all", 0.2, 2, 30.0),
    "ring300-d3-l300": (300, "all", 0.2, 3, 300.0),
    "ring1000-d2-even": (1000, "even", 0.0, 2, 30.0),
    "ring1000-d2": (1000, "all", 0.2, 2, 30.0),         # issue 32's jittered 10^3 case: 258 s
    "ring1000-d3-l300": (1000, "all", 0.2, 3, 300.0),   # actuators leave: 244 reweighted iterations (294, 141 s,
                                                        # with the Anderson window of 6 before)
}


def one(name: str, solver: str) -> dict:
    from mesocircuit.synthesis import RunSettings, SynthesisProblem, ring, synthesize

    n, actuated, jitter, d, lam = CASES[name]
    plant = ring(n, actuated=actuated, jitter=jitter, seed=1)
    problem = SynthesisProblem(horizon=20, locality=d, comm_speed=None if d is None else 1, act_delay=0, rfd=lam)
    setups, solves = [0], [0.0]
    try:   # the reweighted solves' profile: setups built (active sets met) and seconds in the solves
        from mesocircuit.synthesis import reweighted

        prepare, solve = reweighted.ReweightedH2._prepare, reweighted.ReweightedH2.solve

        def counted_prepare(self, act):
            setups[0] += self._key != act.tobytes()
            return prepare(self, act)

        def timed_solve(self, act, weight):
            t = time.perf_counter()
            out = solve(self, act, weight)
            solves[0] += time.perf_counter() - t
            return out

        reweighted.ReweightedH2._prepare, reweighted.ReweightedH2.solve = counted_prepare, timed_solve
    except (ImportError, AttributeError):   # a baseline without them
        pass
    t0 = time.perf_counter()
    r = synthesize(plant, problem, RunSettings(solver=solver, quiet=True, lqr_reference=n <= 1100)).rfd
    return {"seconds": time.perf_counter() - t0, "solver": r.solver, "iterations": r.iterations,
            "objective": r.objective, "kept": r.kept.tolist(), "final_h2": r.final_h2, "setups": setups[0],
            "solve_seconds": solves[0]}


def run(path: Path, name: str, solver: str, timeout: float) -> dict | None:
    env = {**os.environ, "PYTHONPATH": str(path), "MPLBACKEND": "Agg"}
    try:
        done = subprocess.run([sys.executable, __file__, "--one", name, solver], capture_output=True, text=True,
                              env=env, timeout=timeout, cwd=str(path))
    except subprocess.TimeoutExpired:
        return {"seconds": float("inf"), "timeout": timeout}
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"rc {done.returncode}"}
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="all")
    parser.add_argument("--baseline", default=None, help="a git revision to time beside the working tree")
    parser.add_argument("--exact-max", type=int, default=1000, help="largest ring solved by cvxpy too")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per run (default 900)")
    parser.add_argument("--repeat", type=int, default=2,
                        help="runs of auto and of cvxpy per case, alternating; the fastest of each is kept (default 2)")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "rfd_scale.txt"),
                        help="where the table is written too (default benchmarks/results/rfd_scale.txt)")
    parser.add_argument("--one", nargs=2, metavar=("CASE", "SOLVER"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one(*args.one)))
        return
    names = list(CASES) if args.cases == "all" else args.cases.split(",")
    lines, summary = [], []

    def say(text=""):
        print(text, flush=True)
        lines.append(text)

    say(f"rfd_scale: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.1f} at the start; auto and cvxpy: the fastest of {args.repeat} runs")
    with tempfile.TemporaryDirectory() as tmp:
        old = None
        if args.baseline:
            old = Path(tmp) / "baseline"
            old.mkdir()
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.baseline, "mesocircuit"],
                                     capture_output=True, check=True).stdout
            subprocess.run(["tar", "-x", "-C", str(old)], input=archive, check=True)
        for name in names:
            rows = _case(name, old, args)
            summary.append((name, rows))
            for line in _case_lines(name, rows):
                say(line)
    say()
    say("side by side (whole rfd syntheses, seconds; target auto / cvxpy <= 1.2):")
    say(f"  {'case':<20} {'auto':>8} {'path':<15} {'cvxpy':>8} {'ratio':>6}  {'reweighted alone':>17}")
    for name, rows in summary:
        a, e, c = rows.get("auto", {}), rows.get("cvxpy", {}), rows.get("columnwise", {})
        ratio = a["seconds"] / e["seconds"] if "objective" in a and "objective" in e else float("nan")
        say(f"  {name:<20} {a.get('seconds', float('nan')):8.2f} {a.get('solver', '-'):<15} "
            f"{e.get('seconds', float('nan')):8.2f} {ratio:6.2f}  {c.get('seconds', float('nan')):8.2f} s "
            f"({c.get('iterations', 0)} it.)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n")


def _case(name: str, old, args) -> dict:
    rows = {}
    if old is not None:
        rows["before auto"] = run(old, name, "auto", args.timeout)
    exact = CASES[name][0] <= args.exact_max
    runs = {"auto": [], "cvxpy": []}
    for _ in range(max(1, args.repeat)):   # alternating, so that a busy spell of the machine hits both
        runs["auto"].append(run(ROOT, name, "auto", args.timeout))
        if exact:
            runs["cvxpy"].append(run(ROOT, name, "cvxpy", args.timeout))
    rows["auto"] = _fastest(runs["auto"])
    rows["columnwise"] = run(ROOT, name, "columnwise", args.timeout)
    if exact:
        rows["cvxpy"] = _fastest(runs["cvxpy"])
    return rows


def _fastest(results: list[dict]) -> dict:
    """The fastest of the runs that finished (an error or a timeout when none did)."""
    done = [r for r in results if "seconds" in r and "error" not in r]
    return min(done, key=lambda r: r["seconds"]) if done else results[-1]


def _case_lines(name: str, rows: dict) -> list[str]:
    n, actuated, _, d, lam = CASES[name]
    out = [f"{name} (n = {n}, actuated {actuated}, d = {d}, lambda = {lam:g}):"]
    exact = rows.get("cvxpy")
    for label, r in rows.items():
        if "error" in r:
            out.append(f"  {label:<12} error: {r['error']}")
            continue
        if "timeout" in r:
            out.append(f"  {label:<12} over {r['timeout']:.0f} s")
            continue
        extra = ""
        if exact and "objective" in exact and label != "cvxpy":
            gap = abs(r["objective"] - exact["objective"]) / abs(exact["objective"])
            extra = (f"; {r['seconds'] / exact['seconds']:.2f} x cvxpy, objective gap {gap:.1e}, same kept "
                     f"{r['kept'] == exact['kept']}")
        if label == "columnwise" and r.get("iterations"):
            extra += (f"; {r.get('solve_seconds', 0.0) / r['iterations']:.4f} s per iteration, "
                      f"{r.get('setups', 0)} setup(s) built")
        out.append(f"  {label:<12} {r['seconds']:8.2f} s  {r['solver']:<14} {r['iterations']:4d} iteration(s), "
                   f"keeps {len(r['kept'])}, objective {r['objective']:.10g}{extra}")
    return out


if __name__ == "__main__":
    main()
