"""Building and running the generated harness from Python: `make` in the output folder, the two
harness command lines, and the --float32 realization error (harness output against the vectorized
executor's double-precision run, on impulses)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np

from mesocircuit.core.arrays import unique
from mesocircuit.ccode.meta import plant_facts
from mesocircuit.core.errors import InputError, MesocircuitError
from mesocircuit.graph.execute import simulate_batch
from mesocircuit.graph.ir import SignalGraph

__all__ = ["require_compiler", "make", "run_impulse", "run_disturbance", "parse_states", "float32_error",
           "FLOAT32_IMPULSES"]

FLOAT32_IMPULSES = 64   # impulses the --float32 measurement runs at most (evenly spread over the states)


def require_compiler() -> None:
    missing = [tool for tool in ("cc", "make") if shutil.which(tool) is None]
    if missing:
        raise MesocircuitError(f"{' and '.join(missing)} not found, so the generated C code cannot be built here; "
                               f"install a C compiler (Debian/Ubuntu: apt-get install gcc make; macOS: "
                               f"xcode-select --install)")


def make(folder, target: str = "closed_loop", jobs: int = 2) -> subprocess.CompletedProcess:
    """Run make in `folder`; raise with the compiler's messages when the build fails."""
    require_compiler()
    proc = subprocess.run(["make", "-s", f"-j{jobs}", "-C", str(folder), target], capture_output=True, text=True)
    if proc.returncode != 0:
        raise MesocircuitError(f"building the generated code in {folder} failed:\n{proc.stderr.strip()[-4000:]}")
    return proc


def parse_states(text: str, n_states: int) -> np.ndarray:
    rows = [line.split() for line in text.splitlines() if line.strip()]
    out = np.array(rows, dtype=float)
    if out.ndim != 2 or out.shape[1] != n_states:
        raise MesocircuitError(f"the harness printed rows of {out.shape[-1] if out.ndim == 2 else '?'} numbers, "
                               f"expected {n_states}")
    return out


def _run(folder, args, n_states: int, stdin: str | None = None, binary: str = "closed_loop") -> np.ndarray:
    exe = Path(folder) / binary
    if not exe.exists():
        raise InputError(f"{exe} does not exist; build it first (make -C {folder})")
    proc = subprocess.run([str(exe), *map(str, args)], input=stdin, capture_output=True, text=True)
    if proc.returncode != 0:
        raise MesocircuitError(f"{exe} {' '.join(map(str, args))} failed (exit {proc.returncode}): "
                               f"{proc.stderr.strip()}")
    return parse_states(proc.stdout, n_states)


def run_impulse(folder, state: int, steps: int, n_states: int) -> np.ndarray:
    """x(0..steps) for w(0) = e_state: array (steps + 1, n_states)."""
    return _run(folder, [state, steps], n_states)


def run_disturbance(folder, w: np.ndarray) -> np.ndarray:
    """x(0..steps) for the disturbance rows w (steps, n_states), fed through --stdin."""
    w = np.asarray(w, dtype=float)
    text = "\n".join(" ".join(repr(float(v)) for v in row) for row in w) + "\n"
    return _run(folder, ["--stdin", w.shape[0]], w.shape[1], stdin=text)


def impulse_states(n_states: int, limit: int = FLOAT32_IMPULSES) -> np.ndarray:
    if n_states <= limit:
        return np.arange(n_states)
    return unique(np.linspace(0, n_states - 1, limit).round().astype(np.int64))


def float32_error(folder, graph: SignalGraph, steps: int) -> dict:
    """Largest |x_float32(t) - x(t)| over t <= steps and the impulses of impulse_states, x from the
    vectorized executor in double; with the peak |x| it is relative to."""
    n = plant_facts(graph).n_states
    states = impulse_states(n)
    w = np.zeros((states.size, steps, n))
    w[np.arange(states.size), 0, states] = 1.0
    trace = simulate_batch(graph, w)
    want = np.concatenate([trace.x, trace.x_final[:, None, :]], axis=1)
    err, peak = 0.0, 0.0
    for q, j in enumerate(states.tolist()):
        got = run_impulse(folder, j, steps, n)
        err = max(err, float(np.abs(got - want[q]).max()))
        peak = max(peak, float(np.abs(want[q]).max()))
    return {"max_error": err, "peak": peak, "relative_error": err / peak if peak else 0.0,
            "impulses": int(states.size), "steps": int(steps),
            "states": states.tolist() if states.size < n else "all"}
