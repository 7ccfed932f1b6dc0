"""C backend at scale: a ring of n nodes (d = 2, c = 1, T = 20) generated table-driven and built by cc.

Prints generation time, compile time (make, -O2), binary size and the time per closed-loop step of
the harness next to the Python vectorized executor's, and checks that both give the same trajectory.
Aim (issue 15): n = 10^4 generated and built within 2 minutes; the C step no slower than the
vectorized executor.
Usage: python benchmarks/codegen_scale.py [--nodes 10000] [--steps 200] [--out DIR] [--jobs 2]
"""

import argparse
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from mesocircuit.ccode import codegen
from mesocircuit.ccode.build import make, parse_states
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.graph import lower, simulate
from mesocircuit.synthesis import RunSettings, SynthesisProblem, ring, synthesize


def _timed_run(exe: Path, args, stdin=None):
    start = time.perf_counter()
    proc = subprocess.run([str(exe), *map(str, args)], input=stdin, capture_output=True, text=True, check=True)
    return time.perf_counter() - start, proc.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, default=10_000)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--out", help="output folder (default: a temporary one)")
    parser.add_argument("--jobs", type=int, default=2, help="parallel make jobs")
    args = parser.parse_args()
    n, steps = args.nodes, args.steps
    start = time.perf_counter()
    maps = synthesize(ring(n), SynthesisProblem(method="sls", locality=2, comm_speed=1, horizon=20),
                      RunSettings(lqr_reference=False))
    compiled = compile_maps(maps)
    prep = time.perf_counter() - start
    graph = compiled.graph
    with tempfile.TemporaryDirectory(prefix="codegen-scale-") as tmp:
        out = Path(args.out or tmp)
        start = time.perf_counter()
        code = codegen(compiled, out, variant="table")
        gen = time.perf_counter() - start
        size_src = sum((out / f).stat().st_size for f in code.files)
        start = time.perf_counter()
        make(out, "closed_loop", jobs=args.jobs)
        build = time.perf_counter() - start
        make(out, "closed_loop_quiet", jobs=args.jobs)
        binary = (out / "closed_loop").stat().st_size

        rng = np.random.default_rng(0)
        w = rng.standard_normal((steps, n))
        text = "\n".join(" ".join(repr(float(v)) for v in row) for row in w) + "\n"
        # the quiet binary runs the same loop and prints only x(steps); an impulse needs no input
        # parsing, and subtracting a 1-step run removes the process start-up
        t_full, _ = _timed_run(out / "closed_loop_quiet", [0, steps])
        t_one, _ = _timed_run(out / "closed_loop_quiet", [0, 1])
        c_step = max(t_full - t_one, 0.0) / (steps - 1)
        t_print, printed = _timed_run(out / "closed_loop", ["--stdin", steps], text)
        t_quiet_stdin, last = _timed_run(out / "closed_loop_quiet", ["--stdin", steps], text)

        start = time.perf_counter()
        low = lower(graph)
        t_lower = time.perf_counter() - start
        start = time.perf_counter()
        trace = simulate(low, w)
        py_step = (time.perf_counter() - start) / steps
        x_c = parse_states(printed, n)
        want = np.concatenate([trace.x, trace.x_final[None]])
        rel = float(np.abs(x_c - want).max() / np.abs(want).max())
        assert np.array_equal(parse_states(last, n)[0], x_c[-1]), "quiet and printing harness disagree"

    rep = code.resources
    print(f"ring n={n:,} d=2 c=1 T=20, table-driven C (synthesis + compile {prep:.1f} s, not counted)")
    print(f"generation             {gen:8.2f} s   ({len(code.files)} files, {size_src / 2**20:.1f} MiB of C)")
    print(f"build (make -j{args.jobs}, -O2)  {build:8.2f} s   (generation + build {gen + build:.1f} s; aim <= 120 s)")
    print(f"binary size            {binary / 2**20:8.2f} MiB")
    print(f"C step (harness)       {c_step * 1e3:8.3f} ms   (whole closed loop: controllers, links, plant; "
          f"printing x(t) as %.17g text adds {(t_print - t_quiet_stdin) / steps * 1e3:.1f} ms/step)")
    print(f"Python vectorized step {py_step * 1e3:8.3f} ms   (lowering once: {t_lower:.2f} s)")
    print(f"C / vectorized         {c_step / py_step:8.3f}")
    print(f"harness vs executor    {rel:.2e} (max |difference| / peak over {steps} random steps)")
    print(f"state {int(rep.state_bytes.sum()) / 2**20:.2f} MiB, {int(rep.delay_cells.sum()):,} cells, "
          f"{int(rep.multiply_adds.sum()):,} multiply-adds and {int(rep.messages_sent.sum()):,} messages per step")


if __name__ == "__main__":
    main()
