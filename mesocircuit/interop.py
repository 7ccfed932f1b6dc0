"""python-control interop: `from_statespace` turns a `control.StateSpace` into a Plant (a continuous-time
one sampled with a zero-order hold when given dt; for output feedback also the Measurement from its C),
`to_statespace` turns a compiled controller into a discrete-time StateSpace (at the plant's sampling time)
from x to u (a controller of measurements: from y to u), so that
python-control's `feedback` / `interconnect` with the plant reproduces the closed loop.

python-control is an optional extra (`pip install mesocircuit[control]`); it is imported on use.
"""

from __future__ import annotations

import numpy as np

from mesocircuit.core.errors import InputError

__all__ = ["from_statespace", "to_statespace", "STATESPACE_STATE_LIMIT"]

# python-control stores a StateSpace dense: the SLS patch controller has n (T - 1) states
STATESPACE_STATE_LIMIT = 20000


def _control():
    try:
        import control
    except ImportError:  # pragma: no cover - the test extras install it
        raise InputError("python-control is not installed; install the extra: pip install 'mesocircuit[control]'") \
            from None
    return control


def from_statespace(sys, state_node=None, actuator_node=None, topology=None, name: str = "statespace",
                    feedback: str = "state", sensor_node=None, sigma_v: float = 0.1, sigma_w: float = 1.0,
                    dt: float | None = None):
    """A Plant from a python-control StateSpace (discrete time, or continuous time sampled by ZOH).

    A discrete-time system gives its A and B; with feedback "state", C and D play no part (the
    controller feeds back the state). A continuous-time system is sampled every `dt` with a
    zero-order hold (the plant's `discretization` says so, and the report too). The node maps and
    topology default as for plant files: one state per node, actuators at the node their B column
    drives, nodes joined where A couples them (for a sampled system: where the continuous-time A
    couples them). The plant keeps the system's sampling time (``plant.dt``; None for dt = True),
    which `to_statespace` gives the controller. python-control is an optional extra
    (``pip install 'mesocircuit[control]'``).

    Parameters
    ----------
    sys : control.StateSpace
        The plant; D must be zero for output feedback.
    state_node, actuator_node : array_like of int, optional
        The node of each state and of each actuator (0-based).
    topology : networkx.Graph or array_like of int, optional
        A graph on the nodes 0..N-1, or k x 2 node pairs.
    name : str, default "statespace"
        The plant's name.
    feedback : {"state", "output"}, default "state"
        With "output", also return the measurement y = C x + v from the system's C.
    sensor_node : array_like of int, optional
        Output feedback: the node of each sensor (default: the node of the states each row of C
        reads).
    sigma_v, sigma_w : float, default 0.1 and 1.0
        Output feedback: the standard deviations of the measurement and process noise.
    dt : float, optional
        The sampling time for a continuous-time system (required for one; refused for a
        discrete-time one with another time base).

    Returns
    -------
    Plant or tuple of (Plant, Measurement)
        A Plant for feedback "state"; (Plant, Measurement) for feedback "output".

    Raises
    ------
    TypeError
        `sys` is not a control.StateSpace.
    InputError
        A continuous-time system without dt, a time base of None, node maps or a topology that do
        not fit, a nonzero D with output feedback, or python-control not installed.

    Examples
    --------
    >>> import numpy as np, control
    >>> import mesocircuit as mc
    >>> ring = mc.ring()
    >>> sys = control.ss(ring.dense_A(), ring.dense_B(), np.eye(8), 0, True)
    >>> plant = mc.from_statespace(sys, actuator_node=[0, 2, 4, 6])
    >>> plant.n_nodes, plant.actuated_nodes.tolist(), plant.dt is None
    (8, [0, 2, 4, 6], True)
    """
    control = _control()
    from mesocircuit.io.plant_files import discretized_plant
    from mesocircuit.io.plant_matrices import build_plant

    if not isinstance(sys, control.StateSpace):
        raise TypeError(f"from_statespace needs a control.StateSpace, got {type(sys).__name__}; convert a "
                        f"transfer function with control.ss(tf)")
    continuous = control.isctime(sys, strict=True)
    if continuous and dt is None:
        A = np.asarray(sys.A, dtype=float)
        fastest = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
        hint = (f"dt <= {0.1 / fastest:.3g} (a tenth of the fastest time constant, 1/{fastest:.3g})"
                if fastest > 0 else "your controller's sampling time")
        raise InputError(f"the StateSpace is continuous-time (dt = 0) but mesocircuit synthesizes discrete-time "
                         f"controllers; give its sampling time, from_statespace(sys, dt=...), to have it discretized by "
                         f"zero-order hold here, or discretize it first, e.g. control.c2d(sys, dt) with {hint}")
    if sys.dt is None:
        raise InputError("the StateSpace has dt = None (time base unknown); give dt = True or the sampling time")
    if not continuous and dt is not None:
        raise InputError(f"the StateSpace is already discrete-time (dt = {sys.dt}), so dt = {dt!r} has nothing to "
                         f"discretize; drop dt (the plant keeps the system's sampling time)")
    if feedback not in ("state", "output"):
        raise InputError(f"from_statespace: feedback must be 'state' or 'output', got {feedback!r}")
    plant = build_plant(np.asarray(sys.A), np.asarray(sys.B), state_node, actuator_node, topology, name=name,
                        where="StateSpace")
    if continuous:
        plant = discretized_plant(plant, dt, "python-control StateSpace", "StateSpace")
    elif sys.dt is not True:
        plant = _with_sampling_time(plant, float(sys.dt))
    if feedback == "state":
        return plant
    from mesocircuit.io.plant_matrices import measurement_from_matrices

    D = np.asarray(sys.D, dtype=float)
    if D.size and np.any(D != 0):
        raise InputError("StateSpace: D is not zero, but output feedback measures y = C x + v (no feedthrough from u "
                         "to y); move the feedthrough into the plant, or set D = 0")
    return plant, measurement_from_matrices(plant, np.asarray(sys.C), sensor_node, sigma_v=sigma_v, sigma_w=sigma_w,
                                            where="StateSpace")


def _with_sampling_time(plant, dt: float):
    from dataclasses import replace

    return replace(plant, dt=dt)


def _plant_dt(source):
    """The sampling time of the plant behind `source` (its maps' plant), or None where it is unknown."""
    maps = source if hasattr(source, "plant") and hasattr(source, "horizon") else getattr(source, "maps", None)
    return getattr(getattr(maps, "plant", None), "dt", None)


def _controller_of(source):
    """(realization, gains, T, n, m, plant) of a CompiledController, SignalGraph or ClosedLoopMaps. A
    graph is read back by the realization it records (its provenance), never guessed from its blocks;
    maps are taken whole (every gain) in their method's default realization."""
    from mesocircuit.realizations.compile import CompiledController
    from mesocircuit.graph.ir import SignalGraph
    from mesocircuit.realizations import realization_for, realization_of_graph
    from mesocircuit.synthesis import ClosedLoopMaps

    if isinstance(source, ClosedLoopMaps):
        real = realization_for(source.method)
        return real, real.candidate_gains(source), source.horizon, source.n_states, source.n_inputs, source.plant
    graph = source.graph if isinstance(source, CompiledController) else source
    if not isinstance(graph, SignalGraph):
        raise TypeError(f"to_statespace needs a compiled controller (compile_maps), a "
                        f"SignalGraph or ClosedLoopMaps, got {type(source).__name__}")
    real = realization_of_graph(graph, "to_statespace")
    gains = real.read_gains(graph)
    return real, gains, int(gains.k.max(initial=1)), graph.n_states, graph.n_inputs, graph.plant


def to_statespace(compiled, dt=None):
    """A compiled controller as a python-control StateSpace, from x to u (output feedback: y to u).

    The inputs are named x[i] (n of them), the outputs u[p] (m); the matrices come from the
    realization the graph records (for the SLS patch the delta-hat history is the state, for LQR
    D = K and no state). Closing the loop with the plant in python-control (``feedback``,
    ``interconnect``) reproduces the closed loop. M-Design reads the sensed disturbance w, not x,
    and has no x -> u form here.

    Parameters
    ----------
    compiled : CompiledController, SignalGraph or ClosedLoopMaps
        The controller; maps are taken whole (every gain) in their method's default realization.
    dt : float or True, optional
        The controller's sampling time (default: the plant's ``plant.dt``, or True, discrete with
        no stated time, where the plant states none).

    Returns
    -------
    control.StateSpace
        Named "controller", at the sampling time `dt`.

    Raises
    ------
    TypeError
        `compiled` is none of the types above.
    InputError
        M-Design, a controller with more than 20,000 states (too many for a dense StateSpace), or
        python-control not installed.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> built = mc.compile_spec(mc.load_spec(mc.example_path("paper_ring.toml")))
    >>> controller = mc.to_statespace(built.compiled)
    >>> controller.ninputs, controller.noutputs, controller.nstates
    (8, 4, 152)
    >>> controller.input_labels[:2], controller.output_labels[:2]
    (['x[0]', 'x[1]'], ['u[0]', 'u[1]'])
    """
    control = _control()
    if dt is None:
        dt = _plant_dt(compiled)
        dt = True if dt is None else dt
    real, gains, T, n, m, plant = _controller_of(compiled)
    if hasattr(real, "statespace_of_graph"):   # a controller of measurements (conventions section 9): y -> u
        graph = compiled.graph if hasattr(compiled, "graph") else compiled
        return _graph_statespace(control, real, graph, dt)
    states = real.statespace_size(n, m, T)
    if states > STATESPACE_STATE_LIMIT:
        raise InputError(f"the controller would have {states:,} states, more than the "
                         f"{STATESPACE_STATE_LIMIT:,} a dense python-control StateSpace should hold; use a "
                         f"smaller plant or horizon, or simulate with mesocircuit's own executors")
    A, B, C, D = real.statespace(gains, n, m, T, plant)
    inputs, outputs = [f"x[{i}]" for i in range(n)], [f"u[{p}]" for p in range(m)]
    return control.ss(A, B, C, D, dt, inputs=inputs, outputs=outputs, name="controller")


def _graph_statespace(control, real, graph, dt):
    """The controller from the inputs its realization names (y[q], the measurements, for section 9's) to u, from
    the graph alone (its gains and what else it records, C)."""
    states = real.statespace_size_of_graph(graph)
    if states > STATESPACE_STATE_LIMIT:
        raise InputError(f"the controller would have {states:,} states, more than the "
                         f"{STATESPACE_STATE_LIMIT:,} a dense python-control StateSpace should hold; use a "
                         f"smaller plant or horizon, or simulate with mesocircuit's own executors")
    A, B, C, D, inputs, outputs = real.statespace_of_graph(graph)
    return control.ss(A, B, C, D, dt, inputs=inputs, outputs=outputs, name="controller")
