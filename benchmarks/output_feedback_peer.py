"""SLSpy against our CLI on SLSpy's output_fdbk_example family, whole process each (DESIGN.md section 9).

The family: a doubly stochastic chain of n states (SLSpy's generate_doubly_stochastic_chain, rho = 1,
alpha = 0.2), every state actuated and sensed (C = I), FIR horizon T = 20, no locality, LQ objective
(Q = I, R_u = I), no measurement noise (sigma_v = 0: SLSpy's objective sums the w and v terms inside one
norm, i.e. fully correlated noises; at sigma_v = 0 that does not matter, so the optima must agree).

For each n: one process runs SLSpy (snapshot in ../shared/peers/SLSpy, put on sys.path; GPL-3.0: run,
never copied) end to end: import, build the chain, synthesize, and save A, B to a plant file; then one
process runs `mesocircuit compile --plant matrices --matrices chain.npz --feedback output
--measurement-noise 0 --locality none --comm-speed inf --fir --horizon 20 --input-weight 1 --json ...`
end to end (synthesis, compile, every pass). Prints both wall times, their ratio, and both costs. A size
where SLSpy takes over --peer-limit seconds (default 300) is stopped and reported as skipped; larger sizes
are then skipped too.

Usage: python benchmarks/output_feedback_peer.py [--sizes 10 20 40 80] [--peer-limit 300]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SLSPY = Path(os.environ.get("SLSPY", "/work/shared/peers/SLSpy"))

# SLSpy's example is built, solved and stored by one script (also the tests' source of the stored numbers)
PEER_SCRIPT = ROOT / "benchmarks" / "store_slspy_reference.py"


def run_peer(n: int, plant_file: Path, limit: float):
    start = time.perf_counter()
    try:
        done = subprocess.run([sys.executable, str(PEER_SCRIPT), "--slspy", str(SLSPY), "--n", str(n),
                               "--out", str(plant_file)],
                              capture_output=True, text=True, timeout=limit)
    except subprocess.TimeoutExpired:
        return None, None
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"SLSpy failed at n = {n}:\n{done.stderr[-2000:]}")
    return seconds, json.loads(done.stdout.strip().splitlines()[-1])["cost"]


def run_ours(plant_file: Path, report: Path):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-m", "mesocircuit.cli", "compile", "--plant", "matrices", "--matrices", str(plant_file),
           "--feedback", "output", "--measurement-noise", "0", "--locality", "none", "--comm-speed", "inf", "--fir",
           "--horizon", "20", "--input-weight", "1", "--json", str(report)]
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"mesocircuit failed ({done.returncode}):\n{done.stderr[-2000:]}")
    return seconds, json.loads(report.read_text())["cost"]["h2"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 40, 80])
    ap.add_argument("--peer-limit", type=float, default=300.0, help="seconds SLSpy may take per size")
    args = ap.parse_args(argv)
    if not (SLSPY / "slspy").is_dir():
        print(f"SLSpy snapshot not found at {SLSPY} (set SLSPY=...)", file=sys.stderr)
        return 2
    print("SLSpy output_fdbk_example family: doubly stochastic chain, rho = 1, alpha = 0.2, all actuated and "
          "sensed, FIR T = 20, no locality, sigma_v = 0; whole process each")
    print(f"{'n':>5} {'SLSpy s':>9} {'ours s':>8} {'ratio':>7} {'SLSpy cost':>14} {'our cost':>14} {'rel diff':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        skipping = False
        for n in args.sizes:
            if skipping:
                print(f"{n:>5}  skipped: SLSpy took over {args.peer_limit:g} s at a smaller size")
                continue
            plant_file = Path(tmp) / f"chain{n}.npz"
            peer_s, peer_cost = run_peer(n, plant_file, args.peer_limit)
            if peer_s is None:
                print(f"{n:>5}  skipped: SLSpy took over {args.peer_limit:g} s (stopped)")
                skipping = True
                continue
            ours_s, ours_cost = run_ours(plant_file, Path(tmp) / f"report{n}.json")
            rel = abs(ours_cost - peer_cost) / abs(peer_cost)
            print(f"{n:>5} {peer_s:>9.2f} {ours_s:>8.2f} {peer_s / ours_s:>7.1f} {peer_cost:>14.8f} "
                  f"{ours_cost:>14.8f} {rel:>9.1e}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
