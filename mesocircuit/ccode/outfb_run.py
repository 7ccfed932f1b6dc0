"""Building and running the output-feedback harness (ccode/outfb.py's C): one impulse in w or in v per run, and the
single-precision error of --float32 against the double-precision execution of the graph."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

from mesocircuit.ccode.outfb_emit import OUTFB_BINARY
from mesocircuit.core.errors import MesocircuitError

__all__ = ["build_outfb", "run_outfb_binary", "outfb_float32_error"]


def build_outfb(folder) -> None:
    """Build the harness in `folder` with make (once: an existing binary is kept); MesocircuitError when it fails."""
    from mesocircuit.ccode.build import require_compiler

    require_compiler()
    folder = Path(folder)
    if (folder / OUTFB_BINARY).exists():
        return
    proc = subprocess.run(["make", "-s", "-j2", "-C", str(folder), OUTFB_BINARY], capture_output=True, text=True)
    if proc.returncode != 0:
        raise MesocircuitError(f"building the generated code in {folder} failed:\n{proc.stderr.strip()[-4000:]}")


def run_outfb_binary(folder, source: str, index: int, steps: int, n_states: int, n_inputs: int):
    """Build (make, once) and run the harness on one impulse; returns (x, u) arrays (steps x n, steps x m)."""
    build_outfb(folder)
    folder = Path(folder)
    done = subprocess.run([str(folder / OUTFB_BINARY), source, str(index), str(steps)], capture_output=True, text=True)
    if done.returncode != 0:
        raise MesocircuitError(f"{folder / OUTFB_BINARY} {source} {index} {steps} failed (exit {done.returncode}): "
                               f"{done.stderr.strip()}")
    out = np.array([[float(v) for v in line.split()] for line in done.stdout.splitlines()]).reshape(steps, -1)
    return out[:, :n_states], out[:, n_states:n_states + n_inputs]


def outfb_float32_error(folder, graph, steps: int | None = None) -> dict:
    """Largest |harness - executed| over x and u, t < steps (default T + 1), on impulses in w (states spread as
    state feedback's, at most codegen.build.FLOAT32_IMPULSES) and in v (sensors, likewise), the executed run being
    the vectorized executor in double (analysis/outfb.run_outfb); with the peak |x|, |u| it is relative to."""
    from mesocircuit.analysis.outfb import run_outfb
    from mesocircuit.ccode.build import impulse_states
    from mesocircuit.realizations.output_feedback import measurement_of_graph

    n, m = graph.n_states, graph.n_inputs
    p = measurement_of_graph(graph)[0].shape[0]
    steps = int(graph.provenance.horizon) + 1 if steps is None else int(steps)
    states, sensors = impulse_states(n), impulse_states(p) if p else np.zeros(0, dtype=np.int64)
    cols = states.size + sensors.size
    W0 = np.zeros((n, cols))
    W0[states, np.arange(states.size)] = 1.0
    V0 = np.zeros((p, cols))
    V0[sensors, states.size + np.arange(sensors.size)] = 1.0
    want_x, want_u = np.zeros((steps, n, cols)), np.zeros((steps, m, cols))
    for k, x, u in run_outfb(graph, lambda t: W0 if t == 0 else 0.0, lambda t: V0 if t == 0 else 0.0, steps, cols):
        want_x[k], want_u[k] = x, u
    err, peak = 0.0, float(max(np.abs(want_x).max(initial=0.0), np.abs(want_u).max(initial=0.0)))
    for c, (source, j) in enumerate([("w", int(j)) for j in states] + [("v", int(q)) for q in sensors]):
        x, u = run_outfb_binary(folder, source, j, steps, n, m)
        err = max(err, float(np.abs(x - want_x[:, :, c]).max(initial=0.0)),
                  float(np.abs(u - want_u[:, :, c]).max(initial=0.0)))
    return {"max_error": err, "peak": peak, "relative_error": err / peak if peak else 0.0, "impulses": int(cols),
            "steps": steps, "states": states.tolist() if states.size < n else "all",
            "sensors": sensors.tolist() if sensors.size < p else "all"}
