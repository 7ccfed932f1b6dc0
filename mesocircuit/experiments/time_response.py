"""Time responses of a compiled controller in closed loop with its plant (`mesocircuit simulate`,
`Result.simulate`): a disturbance (impulse, step or seeded noise) in w, or for output feedback in the
measurement noise v, at chosen nodes (every state, or every sensor, of each node), run through the graph
executors (graph/execute.py; output feedback: analysis.outfb.run_outfb, v injected at the measurement
summers), never a separate simulator. Index shift as conventions section 3: w(0) = e_j gives x(k) = R(k) e_j
and u(k) = M(k) e_j; v(0) = e_q gives x(k) = N(k) e_q and u(k) = L(k) e_q. The CSV and the figure
(figures/time_response.py) are built in memory, written by the caller as one unit."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesocircuit.core.errors import InputError
from mesocircuit.graph.ir import SignalGraph

__all__ = ["TimeResponse", "DISTURBANCES", "time_response", "disturbance_sequence", "parse_nodes",
           "MAX_STEPS", "MAX_VALUES"]

DISTURBANCES = ("impulse", "step", "noise")
# a run records (steps x (n + m + p)) doubles, and the CSV writes each as text: refused above these
MAX_STEPS = 100_000
MAX_VALUES = 20_000_000


@dataclass(frozen=True, eq=False)
class TimeResponse:
    """One closed-loop run of a compiled controller with its plant, from rest (`time_response`).

    Arrays have one row per step t = 0..steps-1. ``to_csv()`` gives the run as CSV bytes (header
    `columns`), ``figure()`` a matplotlib figure, ``summary()`` two lines for a terminal.

    Attributes
    ----------
    t : numpy.ndarray, shape (steps,)
        The steps 0..steps-1.
    x : numpy.ndarray, shape (steps, n)
        The plant state x(t).
    u : numpy.ndarray, shape (steps, m)
        The plant input u(t).
    y : numpy.ndarray, shape (steps, p), or None
        The measurement y(t) = C x(t) + v(t) (output feedback; None for state feedback).
    w : numpy.ndarray, shape (steps, n)
        The process disturbance that entered.
    v : numpy.ndarray, shape (steps, p)
        The measurement noise that entered (p = 0 for state feedback).
    disturbance : str
        "impulse", "step" or "noise".
    channel : str
        "w" or "v": where the disturbance entered.
    nodes : tuple of int
        The nodes where it entered (0-based).
    seed : int or None
        The noise seed (noise only).
    state_node, actuator_node : numpy.ndarray of int
        The network node of each column of `x` and of `u`.
    sensor_node : numpy.ndarray of int or None
        The network node of each column of `y` (None without sensors).
    name : str
        The plant's name.
    steps : int
        The number of steps recorded.
    columns : list of str
        The CSV header: t, x0 .. x{n-1}, u0 .. u{m-1} (then y0 .. y{p-1}).

    Examples
    --------
    >>> import mesocircuit as mc
    >>> graph = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml"))).graph
    >>> run = mc.time_response(graph, "step", at=[0, 4], steps=10)
    >>> run.steps, run.channel, run.y is None
    (10, 'w', True)
    >>> run.columns[:3], run.to_csv().decode().splitlines()[1][:4]
    (['t', 'x0', 'x1'], '0,0.')
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    y: np.ndarray | None
    w: np.ndarray
    v: np.ndarray
    disturbance: str
    channel: str
    nodes: tuple
    seed: int | None
    state_node: np.ndarray
    actuator_node: np.ndarray
    sensor_node: np.ndarray | None = None
    name: str = "plant"

    @property
    def steps(self) -> int:
        return int(self.t.size)

    @property
    def columns(self) -> list[str]:
        """The CSV header: t, x0 .. x{n-1}, u0 .. u{m-1} (then y0 .. y{p-1} for output feedback)."""
        cols = ["t"] + [f"x{i}" for i in range(self.x.shape[1])] + [f"u{p}" for p in range(self.u.shape[1])]
        if self.y is not None:
            cols += [f"y{q}" for q in range(self.y.shape[1])]
        return cols

    def to_csv(self) -> bytes:
        """The run as CSV bytes: the header `columns`, then one row per step (full float precision)."""
        parts = [self.t[:, None].astype(float), self.x, self.u] + ([self.y] if self.y is not None else [])
        table = np.hstack(parts)
        lines = [",".join(self.columns)]
        lines += [",".join(f"{int(r[0])}" if j == 0 else repr(float(v)) for j, v in enumerate(r)) for r in table]
        return ("\n".join(lines) + "\n").encode()

    def figure(self, states=None, inputs=None):
        """A matplotlib Figure: the selected states and inputs over time (default: those of the disturbed
        nodes and the most excited others, at most 8 each) and nodes x time heat maps of abs(x) and abs(u)."""
        from mesocircuit.figures.time_response import draw_time_response

        return draw_time_response(self, states=states, inputs=inputs)

    def summary(self) -> str:
        """Two lines for the terminal: what was run, and the peaks of abs(x) and abs(u) with their step."""
        where = "sensors" if self.channel == "v" else "states"
        head = (f"{self.disturbance} in {self.channel} at node(s) {_short(self.nodes)} (every {where[:-1]} of each "
                f"node), {self.steps} steps from rest")
        if self.seed is not None:
            head += f", seed {self.seed}"
        peaks = []
        for label, arr in (("x", self.x), ("u", self.u)):
            if arr.size:
                t, i = np.unravel_index(int(np.argmax(np.abs(arr))), arr.shape)
                peaks.append(f"peak |{label}| {abs(arr[t, i]):.4g} ({label}{i} at t = {t})")
        final = float(np.abs(self.x[-1]).max(initial=0.0))
        return head + "\n  " + "; ".join(peaks) + f"; max |x(t)| at the last step {final:.4g}"


def _short(values) -> str:
    from mesocircuit.analysis.report import short_list

    return f"[{short_list(list(values), 12)}]"


def parse_nodes(value, n_nodes: int, flag: str = "--at") -> tuple:
    """Node indices from "3", "0,2,5", a list, or "all" (0-based); refused with the range otherwise."""
    if isinstance(value, str):
        text = value.strip().lower()
        if text == "all":
            return tuple(range(n_nodes))
        try:
            items = [int(tok) for tok in text.replace(",", " ").split()]
        except ValueError:
            raise InputError(f"{flag} {value!r} is not understood; give 0-based node indices such as 3 or 0,2,5, "
                             f"or all") from None
    elif isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        items = [int(value)]
    else:
        try:
            items = [v for v in value]
        except TypeError:
            raise InputError(f"{flag} must be node indices (0-based), got {value!r}") from None
        if any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) for v in items):
            raise InputError(f"{flag} must be integer node indices (0-based), got {items[:8]}")
        items = [int(v) for v in items]
    if not items:
        raise InputError(f"{flag} names no node; give at least one, e.g. {flag} 0")
    bad = [v for v in items if not 0 <= v < n_nodes]
    if bad:
        raise InputError(f"{flag} node {bad[0]} is out of range: the plant has nodes 0..{n_nodes - 1} (0-based)")
    if len(set(items)) != len(items):
        raise InputError(f"{flag} lists a node twice ({items}); give each node once")
    return tuple(items)


def disturbance_sequence(kind: str, columns, steps: int, width: int, seed: int | None = None) -> np.ndarray:
    """(steps, width) disturbances entering at `columns`: "impulse" 1 at t = 0, "step" 1 at every t,
    "noise" independent standard normal samples (numpy's default_rng(seed): same seed, same sequence)."""
    if kind not in DISTURBANCES:
        raise InputError(f"--disturbance must be one of {', '.join(DISTURBANCES)}, got {kind!r}")
    columns = np.asarray(columns, dtype=np.int64)
    out = np.zeros((steps, width))
    if kind == "impulse":
        out[0, columns] = 1.0
    elif kind == "step":
        out[:, columns] = 1.0
    else:
        rng = np.random.default_rng(0 if seed is None else int(seed))
        out[:, columns] = rng.standard_normal((steps, columns.size))
    return out


def _check_steps(steps, width: int) -> int:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)):
        raise TypeError(f"--steps must be a whole number >= 1, got {steps!r}")
    if steps < 1:
        raise InputError(f"--steps must be a whole number >= 1, got {steps!r}")
    if steps > MAX_STEPS:
        raise InputError(f"--steps {steps} is more than the {MAX_STEPS:,} steps a run records; simulate fewer steps")
    if steps * width > MAX_VALUES:
        raise InputError(f"--steps {steps} would record {steps * width:,} values ({width} signals per step), more "
                         f"than {MAX_VALUES:,}; simulate fewer steps (at most {MAX_VALUES // width:,} here)")
    return int(steps)


def _check_seed(seed, kind: str):
    if seed is None:
        return None
    if kind != "noise":
        raise InputError(f"seed (--noise-seed) sets the noise sequence, but the disturbance is {kind!r}; drop it, or use "
                         f"--disturbance noise")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed (--noise-seed) must be a whole number >= 0, got {seed!r}")
    if seed < 0:
        raise InputError(f"seed (--noise-seed) must be a whole number >= 0, got {seed!r}")
    return int(seed)


def time_response(graph, disturbance: str = "impulse", at=0, steps: int = 21, seed: int | None = None,
                  measurement: bool = False, name: str | None = None) -> TimeResponse:
    """Run a compiled controller in closed loop with its plant, from rest, with a disturbance at nodes.

    The disturbance enters w (every state of each chosen node) or, with `measurement`, the
    measurement noise v of an output-feedback controller (every sensor of each chosen node). The
    run goes through the graph executors, never a separate simulator, so an impulse w(0) = e_j
    gives x(k) = R(k) e_j and u(k) = M(k) e_j.

    Parameters
    ----------
    graph : SignalGraph
        The compiled controller with its plant block (``CompiledController.graph``; state or
        output feedback).
    disturbance : {"impulse", "step", "noise"}, default "impulse"
        A unit impulse at t = 0, a unit step from t = 0, or standard normal noise (reproducible by
        `seed`).
    at : int, str or sequence of int, default 0
        The nodes where it enters (0-based; "all" for every node, or text such as "0,2,5").
    steps : int, default 21
        Steps recorded, t = 0..steps-1 (at most 100,000).
    seed : int, optional
        Seed of the noise (default 0); only with disturbance "noise".
    measurement : bool, default False
        Disturb the measurement noise v instead of w (output feedback only).
    name : str, optional
        The plant's name, for the summary and the figure (default "plant").

    Returns
    -------
    TimeResponse
        The run: x, u (and y), the disturbances, and the nodes they entered at.

    Raises
    ------
    TypeError
        `graph` is not a SignalGraph, or `steps` or `seed` is not an integer.
    InputError
        A graph without its plant, an unknown disturbance, a node out of range or listed twice, a
        step count out of range, a seed without noise, or `measurement` on state feedback.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> graph = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml"))).graph
    >>> run = mc.time_response(graph, "impulse", at=3, steps=21)
    >>> run.x.shape, run.u.shape, run.nodes
    ((21, 8), (21, 4), (3,))
    >>> (abs(run.u).max(axis=0) > 1e-3).nonzero()[0].tolist()   # only the actuators at nodes 2 and 4 act
    [1, 2]
    """
    from mesocircuit.realizations.output_feedback import measurement_of_graph

    _check_runnable(graph, disturbance)
    seed = _check_seed(seed, disturbance)
    plant = graph.plant
    n, m = plant.n_states, plant.n_inputs
    state_node = np.asarray(plant.state_node if plant.state_node is not None else np.arange(n))
    actuator_node = np.asarray(plant.actuator_node if plant.actuator_node is not None else np.zeros(m, int))
    nodes = parse_nodes(at, plant.n_nodes)
    outfb = _is_output_feedback(graph)
    if measurement and not outfb:
        raise InputError("--measurement disturbs the measurement noise v of output feedback, but this controller "
                         "feeds back the state; add --feedback output, or drop --measurement")
    C = sensor_node = None
    p = 0
    if outfb:
        C, sensor_node = measurement_of_graph(graph)
        p = C.shape[0]
    steps = _check_steps(steps, 2 * n + m + 2 * p)
    if measurement:
        cols = np.flatnonzero(np.isin(sensor_node, nodes))
        if cols.size == 0:
            raise InputError(f"--at {_short(nodes)}: no sensor sits at these nodes (sensors are at nodes "
                             f"{_short(sorted(set(sensor_node.tolist())))}); pick a sensed node")
        v = disturbance_sequence(disturbance, cols, steps, p, seed)
        w = np.zeros((steps, n))
    else:
        w = disturbance_sequence(disturbance, np.flatnonzero(np.isin(state_node, nodes)), steps, n, seed)
        v = np.zeros((steps, p))
    X, U, Y = _closed_loop(graph, w, v, C if outfb else None)
    return TimeResponse(t=np.arange(steps), x=X, u=U, y=Y, w=w, v=v, disturbance=disturbance,
                        channel="v" if measurement else "w", nodes=nodes, seed=seed if disturbance == "noise" else None,
                        state_node=state_node, actuator_node=actuator_node,
                        sensor_node=None if sensor_node is None else np.asarray(sensor_node),
                        name=str(name) if name is not None else "plant")


def _check_runnable(graph, disturbance: str) -> None:
    """TypeError / InputError unless `graph` is a compiled graph with its plant and `disturbance` is known."""
    if not isinstance(graph, SignalGraph):
        raise TypeError(f"time_response needs a compiled SignalGraph with its plant (CompiledController.graph), "
                        f"got {type(graph).__name__}")
    if graph.plant_block is None or graph.plant.A is None:
        raise InputError("the graph has no plant block (or no plant matrices): compile it with its plant to "
                         "simulate the closed loop")
    if disturbance not in DISTURBANCES:
        raise InputError(f"--disturbance must be one of {', '.join(DISTURBANCES)}, got {disturbance!r}")


def _closed_loop(graph, w: np.ndarray, v: np.ndarray, C) -> tuple:
    """(x, u, y) of the graph's closed loop from rest, driven by w (steps x n) and, with output feedback
    (C, the plant's measurement), by v (steps x p); y is None for state feedback."""
    if C is None:
        from mesocircuit.graph.execute import simulate

        trace = simulate(graph, w)
        return trace.x, trace.u, None
    from mesocircuit.analysis.outfb import run_outfb

    steps, n = w.shape
    X, U = np.empty((steps, n)), np.empty((steps, graph.plant.n_inputs))
    for t, x_t, u_t in run_outfb(graph, lambda t: w[t][:, None], lambda t: v[t][:, None], steps, 1):
        X[t], U[t] = x_t[:, 0], u_t[:, 0]
    return X, U, np.asarray(C @ X.T).T + v


def _is_output_feedback(graph) -> bool:
    from mesocircuit.graph.ir import Role

    return bool(np.any(graph.role == Role.Y))
