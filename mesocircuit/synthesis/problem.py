"""The synthesis problem (the mathematics: method, horizon, locality, delays, weights) and its support
rule, and the run settings (how to solve it: solver, parallelism, progress, LQR reference), which change
how long a solve takes but not its answer."""

from __future__ import annotations

import math
import os
from dataclasses import InitVar, dataclass

import numpy as np

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import LOCALITY_GRAPHS, METHODS, SOLVERS, Method
from mesocircuit.synthesis.display import problem_repr
from mesocircuit.synthesis.scale import check_weight

__all__ = ["SynthesisProblem", "RunSettings", "support_radius", "comm_latency", "worker_count", "METHODS", "SOLVERS",
           "MAX_HOPS", "SCHEDULER_ENV", "DASK_SCHEMES"]

# hop counts (localities, link latencies) are 32-bit integers in the compiled graph's provenance; a
# locality at least the network's diameter constrains nothing, so a larger one is refused, not clamped
MAX_HOPS = 2**31 - 1
# the only place besides --scheduler (and Python code) a Dask scheduler address may come from: never a
# spec or a graph file, since the client unpickles what that cluster returns
SCHEDULER_ENV = "MESOCIRCUIT_SCHEDULER"


@dataclass(frozen=True)
class SynthesisProblem:
    """What to synthesize: the method, horizon, locality, delays, weights and objective.

    The mathematics of one design; how to solve it (solver, processes, progress bar) is a separate
    `RunSettings`. Frozen and checked when built. With locality d, communication speed c and
    actuation delay a, R(k)[i, j] may be nonzero only if hop(i, j) <= min(d, floor(c (k - a)))
    (negative floors count as 0), and M(k)[p, j] only where R(k) may be nonzero for a state at the
    node of actuator p. The sensing delay s adds, for M(k)[p, j], k - 1 >= s + lambda(hop) (M-Design:
    k >= s + lambda), with lambda the link latency; see the conventions page.

    Parameters
    ----------
    method : {"sls", "mdesign", "lqr"}, default "sls"
        SLS state feedback through R and M, M-Design (u = M w, disturbances sensed) or LQR (the
        static DARE gain u = K x, which ignores the locality and delays).
    horizon : int, default 20
        The horizon T >= 1: maps R(k), M(k) for k = 0..T.
    locality : int, optional
        The locality d in hops, >= 0 (None: unconstrained).
    comm_speed : float, optional
        The communication speed c in hops per step, > 0 (None or inf: instantaneous).
    act_delay : int, default 0
        The toolboxes' actuation delay a in steps, 0 <= a <= T.
    fir : bool, default False
        Require A R(T) + B M(T) = 0 (a finite impulse response); otherwise the horizon is
        truncated and the residual is reported.
    state_weight : float or array_like, default 1.0
        Q: a scalar q >= 0 means q I, or an (n_states, n_states) matrix.
    input_weight : float or array_like, default 1e-6
        R_u: a scalar > 0 means R_u = r I, or an (n_inputs, n_inputs) matrix.
    causal : bool, default True
        M-Design only: let M(0) be nonzero (the disturbance is sensed in the same step); False is
        the strictly causal variant.
    sense_delay : int, default 0
        The sensing delay s in steps, 0 <= s <= T.
    objective : {"h2", "hinf", "l1", "eps1", "one-to-one"}, default "h2"
        The closed-loop norm to minimize; all but plain H2 are solved as one cvxpy problem.
    l1_weight : float, default 0.0
        The weight mu; mu > 0 with objective "h2" minimizes H2 + mu L1.
    approx_locality : float, optional
        The weight rob_coeff > 0: relaxes the recursion to R(k+1) = A R(k) + B M(k) + Delta(k) and adds
        rob_coeff * ||[Delta(0) .. Delta(T)]||_inf to the cost (approximate localization;
        None: off).
    robust : float, optional
        SLSpy's SLS_Cons_Robust coefficient, an init-only alias that sets `approx_locality`: approximate
        localization is robust SLS under the problem's locality, robust SLS without one.
    rfd : float, optional
        The weight lambda > 0: adds lambda * sum_p ||row p of M|| (regularization for design, choosing the
        actuators) and re-solves with the surviving actuators (None: off).
    rfd_variant : {"all-k", "m1"}, default "all-k"
        Which rule decides the surviving actuators: every k, or SLSpy's M(1) rule.
    rfd_sensors : float, optional
        Output feedback only: the weight lambda > 0 of a group penalty on the columns of N and L per
        sensor; the design is re-solved with the sensors that survive (None: off).
    locality_graph : {"undirected", "directed"}, default "undirected"
        Count hops on the plant's topology (communication both ways) or along the plant's
        couplings j -> i (A[i, j] != 0, as SLSpy's d-localization does), for every support and
        link latency.

    Attributes
    ----------
    method : Method
        A str enum, equal to and written as its name ("sls", "mdesign", "lqr").
    horizon, locality, comm_speed, act_delay, fir, state_weight, input_weight, causal
        As given (an infinite `comm_speed` becomes None).
    sense_delay, objective, l1_weight, approx_locality, rfd, rfd_variant, locality_graph
        As given.
    T : int
        The horizon as an int.
    directed : bool
        Whether the supports count hops along the directed couplings.

    Raises
    ------
    TypeError
        An integer or number field given as text, None or a bool; a flag (`fir`, `causal`) that
        is not a bool; a scalar weight that is not a number.
    InputError
        An unknown method, objective or locality graph; an integer field given as a float, or out
        of range; a delay beyond the horizon; a weight that is not finite, negative (Q), not
        positive (R_u) or of the wrong shape; a non-positive communication speed.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> problem = mc.SynthesisProblem(locality=2, comm_speed=1, horizon=20)
    >>> str(problem.method), problem.T, problem.locality
    ('sls', 20, 2)
    >>> problem.radius([0, 1, 2, 3]).tolist()    # support radius of R(k), in hops
    [0.0, 1.0, 2.0, 2.0]
    >>> problem.replace(method="lqr").method == "lqr"
    True
    """

    method: str = "sls"
    horizon: int = 20
    locality: int | None = None
    comm_speed: float | None = None
    act_delay: int = 0
    fir: bool = False
    state_weight: object = 1.0
    input_weight: object = 1e-6
    causal: bool = True
    sense_delay: int = 0
    objective: str = "h2"
    l1_weight: float = 0.0
    approx_locality: float | None = None
    rfd: float | None = None
    rfd_variant: str = "all-k"
    rfd_sensors: float | None = None   # output feedback: lambda of the group lasso on the columns of N, L per sensor
    # SLSpy's SLS_Cons_Robust: the same coefficient as approx_locality, which is its localized case (one problem,
    # one field: `robust` sets approx_locality; problem_checks.robust_coefficient)
    robust: InitVar[float | None] = None
    locality_graph: str = "undirected"

    def __repr__(self) -> str:  # one line, for notebooks and logs (synthesis/display.py)
        return problem_repr(self)

    def __post_init__(self, robust=None):
        if robust is not None:
            from mesocircuit.synthesis.problem_checks import robust_coefficient

            object.__setattr__(self, "approx_locality", robust_coefficient(self, robust))
        if self.method not in METHODS:
            raise InputError(f"method '{self.method}' is unknown; choose one of {', '.join(METHODS)}")
        object.__setattr__(self, "method", Method(self.method))   # a str enum: equal to and written as its name
        _check_int("horizon T", self.horizon, minimum=1, hint="use T >= 1 (20 is a good start)")
        if self.locality is not None:
            _check_int("locality d", self.locality, minimum=0, hint="use d >= 0 hops, or None for no locality")
            if self.locality > MAX_HOPS:
                raise InputError(f"locality d = {self.locality} is beyond the {MAX_HOPS:,} hops the compiled graph "
                                 f"can record; any locality of at least the network's diameter constrains nothing: "
                                 f"use \"none\" (None) for no locality bound")
        if self.comm_speed is not None:
            c = self.comm_speed
            if isinstance(c, bool) or not isinstance(c, (int, float, np.integer, np.floating)):
                raise TypeError(f"comm_speed c must be a number of hops per step, got {c!r}")
            if math.isnan(c):
                raise InputError(f"comm_speed c must be a number of hops per step, got {c!r}")
            if c <= 0:
                raise InputError(f"comm_speed c must be > 0 hops per step, got {c}; "
                                 f"use None (or inf) for instantaneous communication")
            if math.isinf(c):
                object.__setattr__(self, "comm_speed", None)
        _check_int("act_delay a", self.act_delay, minimum=0, hint="use a >= 0 steps")
        _check_int("sense_delay s", self.sense_delay, minimum=0,
                   hint="use s >= 0 steps (0: a node's controller sees its own states at once)")
        for name, symbol, why in (("act_delay", "a", "a = T already keeps every response local for the whole "
                                                       "horizon"),
                                  ("sense_delay", "s", "s = T already keeps M(k) zero for every k <= T")):
            value = getattr(self, name)
            if value > self.horizon:
                raise InputError(f"{name} {symbol} = {value} is beyond the horizon T = {self.horizon}; use 0 <= "
                                 f"{symbol} <= T ({why}), or lengthen the horizon")
        _check_bools(self, ("fir", "causal"))
        if not isinstance(self.locality_graph, str) or self.locality_graph not in LOCALITY_GRAPHS:
            raise InputError(f"locality_graph {self.locality_graph!r} is unknown; choose \"undirected\" (hops on the "
                             f"plant's topology, the default) or \"directed\" (hops along the plant's couplings "
                             f"j -> i, A[i, j] != 0, as SLSpy counts them)")
        for name in ("state_weight", "input_weight"):
            value = getattr(self, name)
            if np.isscalar(value):
                if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                    raise TypeError(f"{name} must be a number or a matrix, got {value!r}")
                if not np.isfinite(value) or value < 0 or (name == "input_weight" and value == 0):
                    need = "> 0 (use 1e-6 for a negligible input penalty)" if name == "input_weight" else ">= 0"
                    raise InputError(f"{name} must be finite and {need}, got {value}")
            check_weight(name, value)
        from mesocircuit.synthesis.objectives import check_objective

        check_objective(self)
        if self.approx_locality is not None:
            from mesocircuit.synthesis.problem_checks import check_rob_coeff

            object.__setattr__(self, "approx_locality", check_rob_coeff(self))
        from mesocircuit.synthesis.problem_checks import check_rfd

        check_rfd(self)

    @property
    def directed(self) -> bool:
        """Do the supports count hops along the plant's directed couplings (locality_graph "directed", and a
        locality or a finite communication speed to bound them: with neither, nothing is bounded, whichever
        graph hops are counted on)?"""
        return self.locality_graph == "directed" and not (self.locality is None and self.comm_speed is None)

    @property
    def T(self) -> int:
        return int(self.horizon)

    def radius(self, k) -> np.ndarray:
        """Hop radius of the support of R(k) and M(k), for k (scalar or array)."""
        return support_radius(k, self.locality, self.comm_speed, self.act_delay)

    def sensing_allows(self, k, hops) -> np.ndarray:
        """Whether M(k)[p, j] may be nonzero under the sensing delay, for actuator-to-state hop
        distances `hops` (broadcast against k). s = 0 adds nothing to the radius rule."""
        k = np.asarray(k)
        hops = np.asarray(hops)
        if self.sense_delay == 0 or self.method == Method.LQR:
            return np.ones(np.broadcast_shapes(k.shape, hops.shape), dtype=bool)
        first = 0 if self.method == Method.MDESIGN else 1  # SLS reads delta-hat(t + 1 - k): lag k - 1
        return k - first >= self.sense_delay + comm_latency(hops, self.comm_speed, self.act_delay)

    def replace(self, **changes) -> "SynthesisProblem":
        from dataclasses import replace

        return replace(self, **changes)


# the address schemes dask.distributed's comm layer connects to (its in-process "inproc" excepted:
# nothing outside this process listens there)
DASK_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


@dataclass(frozen=True)
class RunSettings:
    """How to solve a synthesis problem: solver, processes, progress; none of it changes R, M or K.

    Parameters
    ----------
    solver : {"auto", "columnwise", "cvxpy"}, default "auto"
        "auto" and "columnwise" solve each column by a direct KKT solve; "cvxpy" solves one
        Clarabel problem (objectives other than H2 always do).
    n_jobs : int, optional
        Worker processes for the column-wise solver (None: automatic, 1: serial, -1: all cores);
        never more than the cores and the columns.
    scheduler : str, optional
        A Dask scheduler address (e.g. ``"tcp://127.0.0.1:8786"``) to spread the columns over.
        Python code, ``--scheduler`` or the environment variable MESOCIRCUIT_SCHEDULER may name
        one; a spec file may not.
    quiet : bool, default True
        No progress bar.
    lqr_reference : bool, optional
        Compute the LQR cost J_LQR that normalizes the H2 cost (None: when the plant is small
        enough).
    share_identical : bool, default True
        Columns with identical neighbourhoods share one solve (exact; turn off only to measure
        the saving).

    Attributes
    ----------
    solver, n_jobs, scheduler, quiet, lqr_reference, share_identical
        As given.

    Raises
    ------
    TypeError
        An n_jobs that is not an integer, a scheduler that is not a str, or a flag that is not a
        bool.
    InputError
        An unknown solver, an n_jobs of 0 or below -1, or a scheduler that is not a Dask address.

    Examples
    --------
    >>> import mesocircuit as mc
    >>> settings = mc.RunSettings(n_jobs=1)
    >>> settings.solver, settings.quiet
    ('auto', True)
    >>> maps = mc.synthesize(mc.ring(), mc.SynthesisProblem(locality=2, comm_speed=1), settings)
    >>> maps.backend
    'serial'
    """

    solver: str = "auto"
    n_jobs: int | None = None
    scheduler: str | None = None
    quiet: bool = True
    lqr_reference: bool | None = None
    share_identical: bool = True

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise InputError(f"solver '{self.solver}' is unknown; choose one of {', '.join(SOLVERS)}")
        if self.n_jobs is not None:
            _check_int("n_jobs", self.n_jobs, minimum=-1, hint="use 1 for serial, -1 for all cores")
            if self.n_jobs == 0:
                raise InputError("n_jobs must be nonzero: 1 for serial, -1 for all cores, k for k processes")
        if self.scheduler is not None and not isinstance(self.scheduler, str):
            raise TypeError(f"scheduler must be a Dask address (a str) such as tcp://127.0.0.1:8786, "
                            f"got {self.scheduler!r}")
        if self.scheduler is not None:
            scheme, sep, rest = self.scheduler.partition("://")
            if not sep or not rest or scheme.lower() not in DASK_SCHEMES:
                said = f"its scheme {scheme!r} is not one Dask connects to" if sep else "it has no scheme"
                raise InputError(f"scheduler {self.scheduler!r} is not a Dask scheduler address ({said}); give "
                                 f"one such as tcp://127.0.0.1:8786 (schemes: {', '.join(DASK_SCHEMES)}), or drop "
                                 f"--scheduler to run locally")
        _check_bools(self, ("quiet", "share_identical"))
        if self.lqr_reference is not None:
            _check_bools(self, ("lqr_reference",))

    def replace(self, **changes) -> "RunSettings":
        from dataclasses import replace

        return replace(self, **changes)


def available_cores() -> int:
    """The CPU cores this process may run on (its affinity mask, where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def worker_count(n_jobs: int | None, tasks: int, what: str = "n_jobs") -> tuple[int, str]:
    """The worker processes to start for `tasks` independent tasks when `n_jobs` were asked for (None or 1:
    serial, -1: every core): never more than the cores this process may use, nor than the tasks (an idle
    process costs its start-up and its memory). The note says so when an explicit request was lowered
    (empty otherwise); `what` names the request in it ("n_jobs", "--workers")."""
    cores = available_cores()
    wanted = 1 if n_jobs is None else cores if n_jobs == -1 else int(n_jobs)
    workers = max(1, min(wanted, cores, int(tasks)))
    if n_jobs in (None, -1) or workers >= wanted:
        return workers, ""
    why = f"this machine has {cores} core(s)" if cores <= tasks else f"there are only {tasks} task(s) to share"
    return workers, f"{what} = {n_jobs} lowered to {workers} worker process(es): {why}"


def _check_bools(obj, names) -> None:
    for name in names:
        if not isinstance(getattr(obj, name), (bool, np.bool_)):
            raise TypeError(f"{name} must be true or false, got {getattr(obj, name)!r}")


def _check_int(name, value, minimum, hint):
    # no number at all (text, None, a bool) is a TypeError; a float, even a whole one, an InputError
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and not isinstance(value, bool):
            if value.is_integer():
                raise InputError(f"{name} must be an integer, got the float {value}; write {int(value)}")
            raise InputError(f"{name} must be an integer, got {value!r}; {hint}")
        raise TypeError(f"{name} must be an integer, got {value!r}; {hint}")
    if value < minimum:
        raise InputError(f"{name} = {value} is out of range; {hint}")


def support_radius(k, locality, comm_speed, act_delay) -> np.ndarray:
    """min(d, floor(c (k - a))) with negative floors counted as 0 (conventions section 3).

    Returned as float so that 'no locality' is +inf."""
    k = np.asarray(k, dtype=float)
    elapsed = k - act_delay
    if comm_speed is None:
        reach = np.where(elapsed > 0, np.inf, 0.0)
    else:
        # the 1e-9 keeps floor(0.1 * 30) at 3 despite binary rounding
        reach = np.maximum(0.0, np.floor(comm_speed * elapsed + 1e-9))
    d = np.inf if locality is None else float(locality)
    return np.minimum(reach, d)


def comm_latency(hops, comm_speed, act_delay) -> np.ndarray:
    """Link latency lambda(h) = max(0, a + ceil(h / c) - 1) for h >= 1; 0 for h = 0 (own node)."""
    h = np.asarray(hops, dtype=float)
    if comm_speed is None:
        travel = np.zeros_like(h)
    else:
        # a crawling c (1e-300 hops per step) would overflow int64 here: any latency beyond MAX_HOPS steps
        # is already far past every horizon, so it is capped there (no link of it ever delivers)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            travel = np.minimum(np.ceil(h / comm_speed - 1e-9), MAX_HOPS)
    lat = np.maximum(0, act_delay + travel - 1)
    return np.where(h == 0, 0, lat).astype(np.int64)
