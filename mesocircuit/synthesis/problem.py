"""The synthesis problem (the mathematics: method, horizon, locality, delays, weights) and its support
rule, and the run settings (how to solve it: solver, parallelism, progress, LQR reference), which change
how long a solve takes but not its answer."""

from __future__ import annotations

import math
import os
from dataclasses import InitVar, dataclass

import numpy as np

from mesocircuit.errors import InputError
from mesocircuit.methods import LOCALITY_GRAPHS, METHODS, SOLVERS, Method
from mesocircuit.synthesis.scale import check_weight

__all__ = ["SynthesisProblem", "RunSettings", "support_radius", "comm_latency", "worker_count", "METHODS", "SOLVERS",
           "MAX_HOPS", "SCHEDULER_ENV"]

# hop counts (localities, link latencies) are 32-bit integers in the compiled graph's provenance; a
# locality at least the network's diameter constrains nothing, so a larger one is refused, not clamped
MAX_HOPS = 2**31 - 1
# the only place besides --scheduler (and Python code) a Dask scheduler address may come from: never a
# spec or a graph file, since the client unpickles what that cluster returns
SCHEDULER_ENV = "MESOCIRCUIT_SCHEDULER"


@dataclass(frozen=True)
class SynthesisProblem:
    """What to synthesize. `locality` d in hops (None: unconstrained), `comm_speed` c in hops per
    step (None: instantaneous), `act_delay` a in steps (the toolboxes' actuation delay),
    `state_weight` Q (scalar q means qI, or a matrix), `input_weight` R_u (scalar or matrix, > 0),
    `sense_delay` s in steps (a state reaches its own node's controller s steps late: M(k)[p, j] = 0
    unless k - 1 >= s + lambda(hop), DESIGN.md section 3; M-Design: k >= s + lambda).
    `objective`: "h2" (default), "hinf" or "l1"; `l1_weight` mu > 0 with "h2" minimizes H2 + mu L1
    (synthesis/objectives.py; all but plain H2 are solved as one cvxpy/Clarabel problem).
    `approx_locality` rob_coeff > 0 (None: off) relaxes the SLS recursion to R(k+1) = A R(k) + B M(k) + Delta(k)
    and adds rob_coeff * ||[Delta(0) .. Delta(T)]||_inf to the H2 cost (approximate localization, approx_local.py).
    `robust` (an init-only alias, SLSpy's SLS_Cons_Robust) sets the same coefficient: approx_locality is robust SLS
    with the problem's locality, robust SLS without one.
    `rfd` lambda (None: off) adds lambda * sum_p ||row p of M|| and re-solves with the surviving actuators,
    `rfd_variant` "all-k" or SLSpy's "m1" rule for which survive (synthesis/rfd.py). `rfd_sensors` lambda (None: off;
    output feedback only) chooses the sensors the same way, by the columns of N and L (synthesis/rfd_sensors.py).
    `locality_graph` "undirected" (default: hops on the plant's topology, communication both ways) or
    "directed" (hops along the plant's couplings j -> i, A[i, j] != 0, as SLSpy's d-localization counts them):
    the hop of every support (R, M, output feedback's N, L) and of every link latency (DESIGN.md section 2).
    How to solve it (solver, processes, progress bar) is a separate `RunSettings`."""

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

    def __repr__(self) -> str:  # one line, for notebooks and logs (mesocircuit.notebook)
        from mesocircuit.notebook import problem_repr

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
            if isinstance(c, bool) or not isinstance(c, (int, float, np.integer, np.floating)) or math.isnan(c):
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
                    raise InputError(f"{name} must be a number or a matrix, got {value!r}")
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


@dataclass(frozen=True)
class RunSettings:
    """How to solve a problem; none of it changes R, M or K. `solver`: "auto"/"columnwise"
    (a direct KKT solve per column) or "cvxpy" (one Clarabel solve); `n_jobs`: worker processes for the
    column-wise solver (None: automatic, -1: all cores; never more than the cores and the tasks, see
    `worker_count`); `scheduler`: a Dask address to spread columns over (Python code, --scheduler or the
    environment variable MESOCIRCUIT_SCHEDULER may name one, a spec file may not); `quiet`: no progress bar; `lqr_reference`: compute the LQR cost that normalizes the H2 cost
    (None: when the plant is small enough); `share_identical`: columns with identical neighbourhoods
    share one solve (exact; off only to measure the saving)."""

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
        if self.scheduler is not None and not (isinstance(self.scheduler, str) and "://" in self.scheduler):
            raise InputError(f"scheduler must be a Dask address such as tcp://127.0.0.1:8786, "
                             f"got {self.scheduler!r}")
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
            raise InputError(f"{name} must be true or false, got {getattr(obj, name)!r}")


def _check_int(name, value, minimum, hint):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            raise InputError(f"{name} must be an integer, got the float {value}; write {int(value)}")
        raise InputError(f"{name} must be an integer, got {value!r}; {hint}")
    if value < minimum:
        raise InputError(f"{name} = {value} is out of range; {hint}")


def support_radius(k, locality, comm_speed, act_delay) -> np.ndarray:
    """min(d, floor(c (k - a))) with negative floors counted as 0 (DESIGN.md section 3).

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
