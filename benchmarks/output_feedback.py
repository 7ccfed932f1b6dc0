"""Output-feedback SLS synthesis (DESIGN.md section 9) at scale, and against SLSpy.

Paper-ring family (ring(n), a = 1.8, actuators at every 2nd node), every node sensed, sigma_v = 0.1,
d = 2, c = 1, T = 20, truncated, Q = I, R_u = 1e-6. For each n it prints the wall time of the default
(sparse supernodal KKT) solve, the H2 cost per node (translation invariance makes it the same at every
n, so a reader sees the runs are real), the constraint / stationarity residuals, and at n <= --exact the
relative difference to the proximal-multiplier qdldl KKT path. Targets (issue 23): n = 1000 in <= 60 s,
n = 10^4 in <= 10 min, growing linearly.

--peer times SLSpy's output-feedback synthesis (snapshot in ../shared/peers/SLSpy, run from there) and
ours on its doubly stochastic chain (rho = 1, alpha = 0.2, all actuated and sensed, FIR T = 20, no
locality, sigma_v = 0), whole synthesis, at n = 10, 20, 40, 80, and prints the ratio.

Usage: python benchmarks/output_feedback.py [--sizes 100 1000] [--exact 300] [--peer]
"""

import argparse
import sys
import time
from pathlib import Path

import networkx as nx
import numpy as np

from mesocircuit.synthesis import Plant, SynthesisProblem, ring
from mesocircuit.synthesis.output_feedback import measurement, synthesize_output_feedback

PROBLEM = SynthesisProblem(horizon=20, locality=2, comm_speed=1, act_delay=0, fir=False, input_weight=1e-6)


def scale(sizes, exact_limit):
    print(f"{'n':>7} {'time [s]':>9} {'H2 / n':>16} {'constraint res':>15} {'stationarity':>13} {'vs qdldl KKT':>13}")
    for n in sizes:
        plant = ring(n=n)
        meas = measurement(plant, "all", sigma_v=0.1)
        t0 = time.perf_counter()
        maps = synthesize_output_feedback(plant, PROBLEM, meas, solver="sparse", reference=False)
        elapsed = time.perf_counter() - t0
        note = maps.notes[0]
        cres = note.split("constraint residual ")[1].split(",")[0]
        sres = note.split("stationarity residual ")[1]
        diff = ""
        if n <= exact_limit:
            other = synthesize_output_feedback(plant, PROBLEM, meas, solver="kkt", reference=False)
            diff = f"{abs(other.h2_cost - maps.h2_cost) / maps.h2_cost:.1e}"
        print(f"{n:>7} {elapsed:>9.2f} {maps.h2_cost / n:>16.12f} {cres:>15} {sres:>13} {diff:>13}", flush=True)


def _chain(n):
    A = np.diag(np.full(n, 0.6)) + np.diag(np.full(n - 1, 0.2), 1) + np.diag(np.full(n - 1, 0.2), -1)
    A[0, 0] = A[-1, -1] = 0.8
    return Plant(A=A, B=np.eye(n), state_node=np.arange(n), actuator_node=np.arange(n), topology=nx.path_graph(n))


def peer(sizes):
    root = Path(__file__).resolve().parents[2] / "shared" / "peers" / "SLSpy"
    if not (root / "slspy").is_dir():
        root = Path("/work/shared/peers/SLSpy")
    if not (root / "slspy").is_dir():
        print("SLSpy snapshot not found; --peer skipped")
        return
    sys.path.insert(0, str(root))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import slspy
    problem = SynthesisProblem(horizon=20, locality=None, comm_speed=None, fir=True, input_weight=1.0)
    print(f"{'n':>4} {'SLSpy [s]':>10} {'ours [s]':>9} {'ratio':>7} {'SLSpy cost':>18} {'our cost':>18}")
    for n in sizes:
        t0 = time.perf_counter()
        model = slspy.LTI_System(Nx=n, Ny=n, Nw=n, state_feedback=False)
        slspy.generate_doubly_stochastic_chain(system_model=model, rho=1, actuator_density=1, alpha=0.2)
        slspy.generate_BCD_and_zero_initialization(model)
        syn = slspy.SLS(system_model=model, FIR_horizon=20, state_feedback=False)
        syn << slspy.SLS_Obj_LQ()
        syn.synthesizeControllerModel()
        t_peer = time.perf_counter() - t0
        t0 = time.perf_counter()
        plant = _chain(n)
        ours = synthesize_output_feedback(plant, problem, measurement(plant, "all", sigma_v=0.0), reference=False)
        t_ours = time.perf_counter() - t0
        print(f"{n:>4} {t_peer:>10.2f} {t_ours:>9.2f} {t_peer / t_ours:>7.1f} {syn.getOptimalObjectiveValue():>18.12f} "
              f"{ours.h2_cost:>18.12f}", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[100, 1000])
    parser.add_argument("--exact", type=int, default=300, help="compare with the qdldl KKT path up to this n")
    parser.add_argument("--peer", action="store_true", help="time SLSpy against ours at n = 10, 20, 40, 80")
    args = parser.parse_args()
    if args.sizes:
        scale(args.sizes, args.exact)
    if args.peer:
        peer([10, 20, 40, 80])


if __name__ == "__main__":
    main()
