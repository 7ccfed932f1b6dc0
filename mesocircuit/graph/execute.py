"""Execution of a SignalGraph with its plant: a reference interpreter (block by block, in topological
order of the delay-free connections) and a vectorized executor (the step lowered once to a few sparse
matrices). Both implement the per-step semantics in graph/ir.py and return the same Trace.

The schedule is derived from the graph (graph/loops.py): an edge is delay-free when its source has
direct feedthrough (latency 0, as its kind declares in graph/kinds.py); the plant, unit delays and
links of latency >= 1 output stored state, so they start every step already known. A cycle of
delay-free edges is an algebraic loop (GraphError). The vectorized form lives in graph/step_matrices.py.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import SignalGraph
from mesocircuit.graph.kinds import kind_is
from mesocircuit.graph.loops import delay_free_schedule
from mesocircuit.graph.step_matrices import LoweredGraph, closed_loop, lower, traced_blocks

__all__ = ["Trace", "LoweredGraph", "simulate", "simulate_batch", "lower", "delay_free_schedule", "EXECUTORS",
           "run_steps"]

EXECUTORS = ("vectorized", "reference")


@dataclass(frozen=True, eq=False)
class Trace:
    """Signals of one closed-loop run of `steps` steps from x(0) = 0 with all delays/links at 0.

    x        (steps, n_states)   x[t] = x(t), t = 0..steps-1 (so x[0] = 0)
    x_final  (n_states,)         x(steps), the state after the last step
    u        (steps, n_inputs)   u[t] = u(t), the plant input (sum of the edges into each plant port)
    dhat     (steps, n_states)   dhat[t, i] = output of the Role.DELTA summer with index i;
                                 a whole column is NaN where no such summer exists
    xhat     (steps, n_states)   xhat[t, i] = output of the Role.XHAT summer with index i; 0 if none
    executor                     which executor produced it ("vectorized" or "reference")

    From simulate_batch every array gains a leading batch axis: x (batch, steps, n_states), etc.
    """

    x: np.ndarray
    x_final: np.ndarray
    u: np.ndarray
    dhat: np.ndarray
    xhat: np.ndarray
    executor: str

    @property
    def steps(self) -> int:
        return int(self.x.shape[-2])


# ------------------------------------------------------------------ public entry points

def simulate(graph: SignalGraph | LoweredGraph, w, steps: int | None = None,
             executor: str = "vectorized") -> Trace:
    """Run a compiled graph in closed loop with its plant block, from rest, on disturbances `w`.

    x(t+1) = A x(t) + B u(t) + w(t) with x(0) = 0 and every delay and link at 0; u(t) is what the
    graph's controller computes. For an impulse w(0) = e_j the run reproduces the designed maps:
    x(k) = R(k) e_j and u(k) = M(k) e_j.

    Parameters
    ----------
    graph : SignalGraph or LoweredGraph
        A graph with a plant block (``CompiledController.graph``), or a LoweredGraph (from
        ``lower(graph)``) to skip lowering it again.
    w : array_like, shape (steps, n_states)
        The disturbance, ``w[t]`` = w(t).
    steps : int, optional
        The number of steps (default ``len(w)``); if given, `w` must have exactly that many rows.
    executor : {"vectorized", "reference"}, default "vectorized"
        The sparse lowered step, or the block-by-block interpreter (SignalGraph only).

    Returns
    -------
    Trace
        ``x`` (steps, n_states) with ``x[t]`` = x(t) (so ``x[0]`` = 0), ``x_final`` = x(steps),
        ``u`` (steps, n_inputs), ``dhat`` and ``xhat`` (steps, n_states), and ``executor``.

    Raises
    ------
    TypeError
        `graph` is neither a SignalGraph nor a LoweredGraph.
    InputError
        A graph without a plant block, an unknown executor, or a `w` of the wrong shape or with
        NaN or inf entries.

    Examples
    --------
    >>> import numpy as np
    >>> import mesocircuit as mc
    >>> compiled = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> w = np.zeros((21, 8))
    >>> w[0, 3] = 1.0                     # an impulse at node 3
    >>> trace = mc.simulate(compiled.graph, w)
    >>> trace.x.shape, trace.u.shape
    ((21, 8), (21, 4))
    >>> bool(np.allclose(trace.x[5], compiled.maps.R[5].toarray()[:, 3]))    # x(5) = R(5) e_3
    True
    """
    if executor not in EXECUTORS:
        raise InputError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if isinstance(graph, LoweredGraph):
        if executor != "vectorized":
            raise InputError("a LoweredGraph runs only on the vectorized executor; pass the SignalGraph "
                             "to use the reference interpreter")
        low = graph
        n = low.n_states
    else:
        n = closed_loop(graph)[0]
    W = _check_disturbance(w, n, steps, batched=False)
    if executor == "reference":
        return _interpret(graph, W)
    if not isinstance(graph, LoweredGraph):
        low = lower(graph)
    return _unbatch(_run_lowered(low, W[None]))


def simulate_batch(graph: SignalGraph | LoweredGraph, w, steps: int | None = None) -> Trace:
    """Vectorized runs of many disturbance sequences, lowered once: w has shape
    (batch, steps, n_states) and every Trace array gains a leading batch axis."""
    if isinstance(graph, LoweredGraph):
        low = graph
    else:
        low = lower(graph)
    W = _check_disturbance(w, low.n_states, steps, batched=True)
    # all sequences advance together: one sparse x dense product per stage and step (measured
    # 10-20% cheaper per sequence than separate mat-vecs at 8-64 sequences on the 500-node ring)
    return _run_lowered(low, W)


# ------------------------------------------------------------------ checks

def _check_disturbance(w, n: int, steps, batched: bool) -> np.ndarray:
    if steps is not None:
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)):
            raise InputError(f"steps must be a whole number >= 1, got {steps!r}")
        if steps < 1:
            raise InputError(f"steps must be >= 1, got {steps}")
    want = "(batch, steps, n_states)" if batched else "(steps, n_states)"
    try:
        W = np.asarray(w, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"w must be a numeric array of shape {want}: {exc}") from None
    ndim = 3 if batched else 2
    rows = str(steps) if steps is not None else "steps"
    expected = f"(batch, {rows}, {n})" if batched else f"({rows}, {n})"
    if W.ndim != ndim or W.shape[-1] != n or (steps is not None and W.shape[-2] != steps):
        hint = ""
        if W.ndim == ndim - 1 and W.shape[-1:] == (n,):
            hint = " (one row per step: add the steps axis, e.g. w[None] for a single step)"
        elif W.ndim == ndim and W.shape[-2] == n and W.shape[-1] != n:
            hint = " (it looks transposed: pass w.T)" if not batched else " (it looks transposed)"
        raise InputError(f"w must have shape {want} = {expected}, got {W.shape}{hint}")
    if W.shape[-2] < 1:
        raise InputError("steps must be >= 1, but w has no rows")
    if not np.all(np.isfinite(W)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(W))[0])
        raise InputError(f"w contains NaN or inf (first at index {bad}); disturbances must be finite")
    return W


# ------------------------------------------------------------------ vectorized run

def run_steps(low: LoweredGraph, w_at, steps: int, batch: tuple = ()):
    """The vectorized step as a generator: from rest, with disturbance w(t) = w_at(t) (shape
    (n_states,) + batch, or a scalar 0), yield (t, v, r) for t = 0..steps-1, where x(t) =
    v[:n_states] and u(t) = r[n_z:]. v is updated in place after the yield: copy what you keep.
    Per step: one product per stage and one for the update, on v with one column per sequence (a
    single sequence stays 1-D, on scipy's plain mat-vec). Nothing is recorded here, so a caller that
    compares each step as it comes (the realization check) holds only the work vector."""
    nz, n = low.n_z, low.n_states
    nzw = nz + n
    ends = np.cumsum([s.shape[0] for s in low.stages], dtype=np.int64) + nzw
    stages = [(int(e - s.shape[0]), int(e), s) for s, e in zip(low.stages, ends)]
    v = np.zeros((low.n_v,) + tuple(batch))
    for t in range(steps):
        v[nz:nzw] = w_at(t)
        for a, b, stage in stages:
            v[a:b] = stage @ v
        r = low.update @ v
        yield t, v, r
        v[:nz] = r[:nz]


def _run_lowered(low: LoweredGraph, W: np.ndarray) -> Trace:
    """W: (batch, steps, n): every signal of every step recorded (run_steps does the stepping)."""
    batch, steps, n = W.shape
    m, nz = low.n_inputs, low.n_z
    shape = (steps, batch) if batch > 1 else (steps,)
    X, U = np.empty(shape[:1] + (n,) + shape[1:]), np.empty(shape[:1] + (m,) + shape[1:])
    dhat, xhat = np.empty_like(X), np.empty_like(X)
    Wt = np.ascontiguousarray(W.transpose(1, 2, 0)) if batch > 1 else W[0]   # (steps, n[, batch])
    for t, v, r in run_steps(low, Wt.__getitem__, steps, shape[1:]):
        X[t] = v[:n]
        U[t] = r[nz:]
        dhat[t] = v[low.dhat_at]
        xhat[t] = v[low.xhat_at]
    dhat[:, ~low.dhat_present] = np.nan

    def to_batch(a):
        return np.ascontiguousarray(np.moveaxis(a, -1, 0)) if batch > 1 else a[None]

    x_final = r[:n].T.copy() if batch > 1 else r[None, :n].copy()
    return Trace(x=to_batch(X), x_final=x_final, u=to_batch(U), dhat=to_batch(dhat), xhat=to_batch(xhat),
                 executor="vectorized")


def _unbatch(tr: Trace) -> Trace:
    return Trace(x=tr.x[0], x_final=tr.x_final[0], u=tr.u[0], dhat=tr.dhat[0], xhat=tr.xhat[0],
                 executor=tr.executor)


# ------------------------------------------------------------------ reference interpreter

def _interpret(graph: SignalGraph, W: np.ndarray) -> Trace:
    """Block by block, each step: stored-state blocks emit, feedthrough blocks evaluate in schedule
    order, then the plant and every delay/link take in their inputs. Deliberately plain Python: it
    is the executable form of the ir.py semantics that the vectorized executor is checked against."""
    n, m, A, B = closed_loop(graph)
    order = [int(b) for lv in delay_free_schedule(graph) for b in lv]
    summed = (kind_is(graph.kind, "evaluation", "sum")).tolist()
    plant = graph.plant_block
    coefficient = graph.coefficient().tolist()
    inputs: list[list[tuple[int, int, int]]] = [[] for _ in range(graph.n_blocks)]
    plant_in: list[list[tuple[int, int]]] = [[] for _ in range(m)]
    for s, sport, d, dport, sign in zip(graph.src.tolist(), graph.src_port.tolist(), graph.dst.tolist(),
                                        graph.dst_port.tolist(), graph.sign.tolist()):
        if d == plant:
            plant_in[dport].append((s, sport))
        else:
            inputs[d].append((s, sport, sign))
    lat = graph.latency().tolist()
    fifo = {b: deque([0.0] * lat[b], maxlen=lat[b]) for b in range(graph.n_blocks) if b != plant and lat[b] >= 1}
    delta_blk, xhat_blk = traced_blocks(graph, n)

    steps = W.shape[0]
    xs, us = np.zeros((steps, n)), np.zeros((steps, m))
    dhat, xhat = np.full((steps, n), np.nan), np.zeros((steps, n))
    x = np.zeros(n)
    out = [0.0] * graph.n_blocks
    for t in range(steps):
        plant_out = np.r_[x, W[t]].tolist()

        def read(s, sport):
            return plant_out[sport] if s == plant else out[s]

        for b, q in fifo.items():
            out[b] = q[0]                       # the input of L steps ago
        for b in order:
            if summed[b]:                       # evaluation "sum": out = sum of signed inputs
                out[b] = sum(sign * read(s, sp_) for s, sp_, sign in inputs[b])
            else:                               # evaluation "scale": out = coefficient * in
                s, sp_, _ = inputs[b][0]
                out[b] = coefficient[b] * read(s, sp_)
        u = np.array([sum(read(s, sp_) for s, sp_ in plant_in[p]) for p in range(m)])
        for b, q in fifo.items():              # memory: out(t + L) = coefficient * in(t)
            s, sp_, _ = inputs[b][0]
            q.append(coefficient[b] * read(s, sp_))
        xs[t], us[t] = x, u
        for i in range(n):
            if delta_blk[i] >= 0:
                dhat[t, i] = out[delta_blk[i]]
            if xhat_blk[i] >= 0:
                xhat[t, i] = out[xhat_blk[i]]
        x = A @ x + B @ u + W[t]
    return Trace(x=xs, x_final=x, u=us, dhat=dhat, xhat=xhat, executor="reference")
