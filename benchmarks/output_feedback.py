"""Output-feedback SLS synthesis (DESIGN.md section 9) at scale, and against SLSpy.

Paper-ring family (ring(n), a = 1.8, actuators at every 2nd node), every node sensed, sigma_v = 0.1,
d = 2, c = 1, T = 20, truncated, Q = I, R_u = 1e-6. Every point runs in its own process (address space
capped at 8 GB), so the time is end to end (imports, assembly, solve, the maps' residual checks, the
centralized reference where it is computed) and the peak RSS is that point's alone. For each n it
prints the scalable path (solver "auto": the consensus ADMM of outfb_admm above 20000 unknowns) with
its iterations, primal / dual residuals and local-problem classes, and, for n <= --exact, the exact
sparse supernodal KKT (solver "sparse") and the relative cost difference. H2 / n is the same at every
n (translation invariance), so a reader sees the runs are real. Targets (issue 23): n = 1000 in
<= 60 s, n = 10^4 in <= 10 min, growing linearly.

Measured (2-core shared machine, load average 3.7 -> 5.8 during the run; whole process per point):
    n = 100:   ADMM 1.40 s / 108 MB,  exact 1.65 s / 202 MB, cost difference 2.9e-15
    n = 1000:  ADMM 3.47 s / 346 MB,  exact 10.3 s / 1275 MB (25-33 s under load 6-8), difference 2.3e-15
    n = 10^4:  ADMM 42.1 s / 2657 MB (setup 12 s, 100 iterations 27 s); exact not run (~13 GB extrapolated)
    ADMM: 100 iterations at every n, primal 2.9e-12, dual 8.4e-11, 16 + 11 classes of local problems.
    (These ADMM rows were measured at the old tolerance 1e-10. At ADMM_TOL = 1e-8, quiet machine, load 2:
    n = 100 1.63 s / 107 MB, n = 1000 3.21 s / 348 MB (exact 11.9 s / 1264 MB), n = 10^4 30.7 s / 2641 MB;
    65 iterations at every n, primal 3.1e-10, dual 9.3e-9, cost = exact to 2.1e-13.)
    Jittered ring (5 %, seed 1; --jittered 100 1000, load average 7-8 on 2 cores):
      old rule (tol 1e-10): n = 100 483 iterations; n = 1000 2392 iterations, 260 s + 22 s setup
      now (tol 1e-8):       n = 100 243 iterations (2.3 s + 3.9 s setup), cost = exact to 1.3e-13
                            n = 1000 639 iterations (125 s + 77 s setup), cost = exact to 9.5e-13
      the cost is within 1e-6 of the exact one from iteration 18 at both n (0.18 s, 4.2 s of iterating)
      exact (sparse KKT): n = 100 6.1 s, n = 1000 14.6-20.4 s (1.3 GB): "auto" keeps it up to
      ADMM_EXACT_MAX_VARS = 10^6 unknowns and takes the ADMM above:
      n = 10^4 (--jittered 10000 --exact 0, 3.15 M unknowns, load 6.6 falling to 1.4): auto = ADMM, 890 s
      end to end, 4.8 GB peak RSS, 654 iterations, primal 9.9e-9, dual 7.1e-9, feasibility 1.1e-8,
      H2 / n = 1.743042 (n = 1000: 1.743160); 20000 + 15000 local problems, none shared. Before the
      one-factor storage and chunked setup it died at the 8 GB cap; before the stopping rule "auto"
      sent it to the exact path (~13 GB).
      Issue 32 (QR null spaces for the full-rank local problems, one pass per Anderson buffer), the same
      command, load average 8.5 -> 9.7: 579 s end to end, 4.9 GB peak RSS, 654 iterations, primal 9.9e-9,
      dual 7.1e-9, feasibility 1.1e-8, H2 / n = 1.743042301203; with diagonal weights scaling the local
      matrices (no batched Cholesky / inverse) as well, load 6.3 -> 8.5: 402 s, 4.85 GB, the same 654
      iterations, residuals and H2 / n. Paired old / new on the assembled QP, n = 1000, load 8.8 -> 6.6:
      setup 17.2 -> 11.6 s, iterations 32.7 -> 31.9 s (639 both), whole solve 50.0 -> 43.5 s (medians of
      2); an earlier pair at load 9-13 (QR null spaces only): setup 28.5 -> 23.5 s, iterations 51.5 -> 48.3 s;
      n = 3000 175 s both (620 iterations, the same cost to the 7 digits printed); at n = 1000 both equal
      the exact path's cost to 9.5e-13. The iterations are where the rest of the time goes: measured at
      n = 300, the error is 1e-8 everywhere after 60 iterations except the last three steps of the
      truncated horizon (1e-5, still 1e-6 after 400), which the stopping rule's residual waits for.
    SLSpy (whole process): n = 10: 9.9 s vs 2.5 s (3.9x), n = 20: 215 s vs 16.6 s (12.9x); n = 40: SLSpy
    stopped after 8 min; n = 80: SLSpy crashed under the 8 GB cap and ours (no locality: dense
    columns, exact sparse KKT) asked for 21 GB.

--peer times SLSpy's output-feedback synthesis (snapshot in ../shared/peers/SLSpy, run from there)
and ours on its doubly stochastic chain (rho = 1, alpha = 0.2, all actuated and sensed, FIR T = 20, no
locality, sigma_v = 0), whole process each, at n = 10, 20, 40, 80, and prints the ratio.

--jittered N... times the same ring with every entry of A jittered by --jitter-amount (default 0.05,
seed 1): no two local problems alike, so every column and row has its own factorization and the ADMM
needs more iterations. For each n it runs "auto" end to end, the exact path (n <= --exact) and, where
the exact cost is known, a traced ADMM (solver "admm", the QP assembled in the child): the first
iteration (and seconds of iterating) at which the ADMM's cost equals the exact one to 1e-6 relative,
and the iterations and time to its stopping rule (outfb_admm.ADMM_TOL).

Usage: python benchmarks/output_feedback.py [--sizes 100 1000 10000] [--exact 1000] [--jittered 1000]
       [--jitter-amount 0.05] [--peer]
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

MEMORY_CAP = 8 * 2**30
SLSPY_CANDIDATES = (Path(__file__).resolve().parents[2] / "shared" / "peers" / "SLSpy",
                    Path("/work/shared/peers/SLSpy"))


def _cap_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


def _child(args) -> dict:
    """One point, in this (child) process; returns what the parent prints."""
    t0 = time.perf_counter()
    import numpy as np

    if args.one == "peer-slspy":
        root = next(r for r in SLSPY_CANDIDATES if (r / "slspy").is_dir())
        sys.path.insert(0, str(root))
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import slspy
        n = args.n
        model = slspy.LTI_System(Nx=n, Ny=n, Nw=n, state_feedback=False)
        slspy.generate_doubly_stochastic_chain(system_model=model, rho=1, actuator_density=1, alpha=0.2)
        slspy.generate_BCD_and_zero_initialization(model)
        syn = slspy.SLS(system_model=model, FIR_horizon=20, state_feedback=False)
        syn << slspy.SLS_Obj_LQ()
        syn.synthesizeControllerModel()
        return {"cost": float(syn.getOptimalObjectiveValue())}
    from mesocircuit.synthesis import SynthesisProblem, ring
    from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback

    if args.one == "peer-ours":
        import networkx as nx

        from mesocircuit.synthesis import Plant

        n = args.n
        A = np.diag(np.full(n, 0.6)) + np.diag(np.full(n - 1, 0.2), 1) + np.diag(np.full(n - 1, 0.2), -1)
        A[0, 0] = A[-1, -1] = 0.8
        plant = Plant(A=A, B=np.eye(n), state_node=np.arange(n), actuator_node=np.arange(n),
                      topology=nx.path_graph(n))
        problem = SynthesisProblem(horizon=20, locality=None, comm_speed=None, fir=True, input_weight=1.0)
        maps = synthesize_output_feedback(plant, problem, measurement(plant, "all", sigma_v=0.0), reference=False)
        return {"cost": maps.h2_cost, "solver": maps.solver}
    problem = SynthesisProblem(horizon=20, locality=2, comm_speed=1, act_delay=0, fir=False, input_weight=1e-6)
    plant = ring(n=args.n, jitter=args.jitter, seed=1)
    if args.one == "trace":
        return _trace(plant, problem, args.exact_cost)
    t1 = time.perf_counter()
    maps = synthesize_output_feedback(plant, problem, measurement(plant, "all", sigma_v=0.1), solver=args.one)
    out = {"synth": time.perf_counter() - t1, "cost": maps.h2_cost, "solver": maps.solver,
           "feas": float(maps.feasibility_residual.max()), "imports": t1 - t0,
           "normalized": maps.normalized_cost}
    rep = maps.convergence
    if rep is not None:
        out.update(iterations=rep.iterations, primal=rep.primal_residual, dual=rep.dual_residual,
                   classes=f"{rep.classes['column']}+{rep.classes['row']}/{rep.units['column']}+{rep.units['row']}",
                   setup=rep.setup_time, iterate=rep.iterate_time)
    return out


def _trace(plant, problem, exact_cost: float) -> dict:
    """The ADMM on the assembled QP with a monitor: the first iteration whose cost equals `exact_cost` to
    1e-6 relative (and the seconds of iterating until then), and the run to the stopping rule."""
    import numpy as np

    from mesocircuit.synthesis import outfb as ofb
    from mesocircuit.synthesis.outfb.admm import solve_admm
    from mesocircuit.synthesis.weights import weight_matrices

    meas = ofb.measurement(plant, "all", sigma_v=0.1)
    Q, Ru = weight_matrices(plant, problem)
    qp = ofb.assemble(plant, problem, meas, ofb.supports(plant, problem, meas), Q, Ru)
    hit = {}
    start = [None]

    def monitor(it, z):
        if start[0] is None:
            start[0] = time.perf_counter()
        if "it" not in hit and abs(float(z @ (qp.H @ z)) - exact_cost) <= 1e-6 * exact_cost:
            hit.update(it=it, seconds=time.perf_counter() - start[0])

    z, rep = solve_admm(qp, monitor=monitor)
    cost = float(z @ (qp.H @ z))
    return {"hit_it": hit.get("it"), "hit_s": hit.get("seconds"), "iterations": rep.iterations,
            "converged": rep.converged, "setup": rep.setup_time, "iterate": rep.iterate_time,
            "primal": rep.primal_residual, "dual": rep.dual_residual, "rel": abs(cost - exact_cost) / exact_cost,
            "n_vars": int(qp.n_vars), "cost": cost, "check": float(np.isfinite(cost))}


def _run(one: str, n: int, timeout: float, jitter: float = 0.0, exact_cost: float | None = None) -> dict:
    """A point in a fresh process: its result, whole-process wall time and peak RSS."""
    cmd = [sys.executable, __file__, "--one", one, "--n", str(n), "--jitter", str(jitter)]
    if exact_cost is not None:
        cmd += ["--exact-cost", repr(exact_cost)]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, preexec_fn=_cap_memory,
                              env=dict(os.environ))
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout:.0f} s"}
    wall = time.perf_counter() - t0
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"error": f"exit {proc.returncode}: {tail[:100]}", "wall": wall}
    out = json.loads(lines[-1])
    out["wall"] = wall
    return out


def scale(sizes, exact_limit, timeout, jitter=0.0):
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2 cores)" +
          (f"; ring jittered by {jitter:g} (seed 1): one local-problem class per column / row" if jitter else ""))
    print(f"{'n':>6} {'solver':>8} {'wall [s]':>9} {'synth [s]':>9} {'RSS [MB]':>9} {'H2 / n':>16} {'iter':>5} "
          f"{'primal':>8} {'dual':>8} {'feas':>8} {'classes':>16} {'vs exact':>9}")
    for n in sizes:
        runs = [("auto", _run("auto", n, timeout, jitter))]
        if n <= exact_limit:
            runs.append(("sparse", _run("sparse", n, timeout, jitter)))
        exact = runs[-1][1] if len(runs) == 2 and "error" not in runs[-1][1] else None
        for name, r in runs:
            if "error" in r:
                print(f"{n:>6} {name:>8}  {r['error']}", flush=True)
                continue
            diff = f"{abs(r['cost'] - exact['cost']) / exact['cost']:.1e}" if exact and name == "auto" else ""
            it = r.get("iterations", "")
            pr = f"{r['primal']:.1e}" if "primal" in r else ""
            du = f"{r['dual']:.1e}" if "dual" in r else ""
            print(f"{n:>6} {r['solver'][:8]:>8} {r['wall']:>9.2f} {r['synth']:>9.2f} {r['rss'] / 2**20:>9.0f} "
                  f"{r['cost'] / n:>16.12f} {it:>5} {pr:>8} {du:>8} {r['feas']:>8.1e} {r.get('classes', ''):>16} "
                  f"{diff:>9}", flush=True)
        if jitter and exact:
            t = _run("trace", n, timeout, jitter, exact_cost=exact["cost"])
            if "error" in t:
                print(f"{n:>6}    trace  {t['error']}", flush=True)
            else:
                hit = "never" if t["hit_it"] is None else f"iteration {t['hit_it']} ({t['hit_s']:.2f} s of iterating)"
                print(f"{n:>6}    trace  cost within 1e-6 of exact at {hit}; stopping rule after {t['iterations']} "
                      f"iterations ({t['iterate']:.2f} s + setup {t['setup']:.2f} s), final difference "
                      f"{t['rel']:.1e}, {t['n_vars']} unknowns", flush=True)
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


def peer(sizes, timeout):
    if not any((r / "slspy").is_dir() for r in SLSPY_CANDIDATES):
        print("SLSpy snapshot not found; --peer skipped")
        return
    print(f"{'n':>4} {'SLSpy [s]':>10} {'ours [s]':>9} {'ratio':>7} {'SLSpy cost':>18} {'our cost':>18}"
          f"  (whole process each)")
    for n in sizes:
        theirs, ours = _run("peer-slspy", n, timeout), _run("peer-ours", n, timeout)
        if "error" in theirs or "error" in ours:
            print(f"{n:>4} SLSpy: {theirs.get('error', 'ok')}; ours: {ours.get('error', 'ok')}", flush=True)
            continue
        print(f"{n:>4} {theirs['wall']:>10.2f} {ours['wall']:>9.2f} {theirs['wall'] / ours['wall']:>7.1f} "
              f"{theirs['cost']:>18.12f} {ours['cost']:>18.12f}", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[100, 1000])
    parser.add_argument("--exact", type=int, default=1000, help="also run the exact sparse KKT up to this n")
    parser.add_argument("--peer", action="store_true", help="time SLSpy against ours at n = 10, 20, 40, 80")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per point")
    parser.add_argument("--jittered", type=int, nargs="*", default=[],
                        help="also time the jittered ring (no two local problems alike) at these n")
    parser.add_argument("--one", help=argparse.SUPPRESS)
    parser.add_argument("--n", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--jitter", type=float, default=0.0, help=argparse.SUPPRESS)
    parser.add_argument("--jitter-amount", type=float, default=0.05, help="relative jitter of A for --jittered")
    parser.add_argument("--exact-cost", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        out = _child(args)
        out["rss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        print(json.dumps(out))
        return
    if args.sizes:
        scale(args.sizes, args.exact, args.timeout)
    if args.jittered:
        scale(args.jittered, args.exact, args.timeout, jitter=args.jitter_amount)
    if args.peer:
        peer([10, 20, 40, 80], args.timeout)


if __name__ == "__main__":
    main()
