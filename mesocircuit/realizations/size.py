"""Size guards, in two phases, so that a problem too big for this machine is refused with the
estimate and how to shrink it, before the memory is spent:

- before synthesis (`check_size`): the supports bound everything; the problem is refused when the
  synthesis itself (every support entry solved, plus one column's KKT system per worker) cannot fit.
  The graph bound (every support entry kept as a gain) is reported but not enforced here: after
  the compile tolerance most entries may be dust (a fully actuated grid keeps ~5 % of them), so
- at compile time (`check_graph_size`, called by the compiler once the gains above the tolerance
  and the delay lines they need are known, before any of them is built) the real graph's size is
  checked against the memory available then."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesocircuit.core.errors import InputError, SizeError
from mesocircuit.graph.meta import MAX_STEPS
from mesocircuit.core.memory import available_memory, cgroup_headroom  # noqa: F401 - public here too
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.hops import node_hops
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import RunSettings, SynthesisProblem, worker_count

__all__ = ["SizeEstimate", "estimate_size", "check_size", "check_size_before_building", "shape_balls", "SHAPE_KINDS",
           "check_graph_size", "check_horizon", "available_memory", "cgroup_headroom", "MAX_HORIZON"]

# bytes per block and per edge in the IR, plus the working memory of construction and analysis
# (measured on the 2000-node ring: peak traced memory is about 6x the final IR arrays)
_BLOCK_BYTES = 27
_EDGE_BYTES = 22
_WORKING_FACTOR = 8.0
# peak memory of compiling and analysing, per block plus edge of the real graph: measured 118 bytes
# on the jittered 10^5-node ring (18.3 M blocks + 27.1 M edges: 0.41 GB before compile, 5.76 GB
# peak) and 164 on the 100 x 100 torus with R_u = 1 (6.0 M blocks + 9.0 M edges, 0.37 -> 2.83 GB)
_GRAPH_ELEMENT_BYTES = 176
# synthesis working memory per support entry: the solved triplets, their concatenation and sort,
# and the CSR maps (measured 107 bytes on the 10^5-node ring, 200 on the 100 x 100 grid with workers)
_ENTRY_BYTES = 200
# the IR stores spectral indices and lags as int16 and block ids as int32
MAX_HORIZON = MAX_STEPS   # k and lag are int16 in the IR (graph/meta.py)
MAX_BLOCKS = int(np.iinfo(np.int32).max)
# column-wise synthesis holds, per worker, one column's dense KKT matrix, its H and C blocks and a
# least-squares fallback copy: about this many (n_var + n_eq)^2 float64 matrices
_KKT_COPIES = 4.0


@dataclass(frozen=True)
class SizeEstimate:
    support_entries: int   # R and M entries the supports allow (upper bound on gains)
    blocks: int
    edges: int
    bytes: int             # synthesis working memory + the graph's construction and analysis (bound)
    synthesis_bytes: int = 0  # of which: the largest column's dense KKT system (per worker)
    solve_bytes: int = 0      # what synthesis needs: the solved entries plus synthesis_bytes

    def describe(self) -> str:
        kkt = (f" (of which ~{self.synthesis_bytes / 2**30:.2f} GiB for the synthesis of one column)"
               if self.synthesis_bytes >= 2**27 else "")
        return (f"~{self.support_entries:,} support entries -> ~{self.blocks:,} blocks and ~{self.edges:,} "
                f"edges, ~{self.bytes / 2**30:.2f} GiB to synthesize, compile and analyse{kkt}")


def _neighbourhood_sizes(plant: Plant, radius: float) -> np.ndarray:
    """Per node, how many nodes lie within `radius` hops (capped BFS on the topology)."""
    if not np.isfinite(radius):
        return np.full(plant.n_nodes, plant.n_nodes, dtype=np.int64)
    table = node_hops(plant, radius)
    return np.diff(table.indptr).astype(np.int64)


def max_support_radius(problem: SynthesisProblem, n_nodes: int) -> float:
    """The largest support radius over k = 0..T. The radius grows with k, so it is the one at T;
    computed with Python numbers only (no array of T + 1 entries, no float of a huge integer).
    A locality beyond the network (>= n_nodes hops) is capped there: it constrains nothing."""
    T, a, c, d = problem.T, problem.act_delay, problem.comm_speed, problem.locality
    if T <= a:
        return 0.0
    reach = math.inf if c is None else max(0.0, float(np.floor(c * (T - a) + 1e-9)))
    if d is not None and d < reach:
        reach = float(min(d, n_nodes))
    return reach


def _kkt_bytes(plant: Plant, problem: SynthesisProblem, reach: np.ndarray, dmax: float) -> int:
    """Dense KKT memory of the largest column (SLS / M-Design, column-wise)."""
    # the local rows: the ball plus what A and B reach from it, i.e. at most one more hop
    wider = _neighbourhood_sizes(plant, dmax + 1 if np.isfinite(dmax) else dmax).max(initial=0)
    return _kkt_of(plant.n_states, plant.n_inputs, plant.n_nodes, problem.T, float(reach.max(initial=0)),
                   float(wider))


def _kkt_of(n: int, m: int, nodes: int, T: int, ball: float, wider: float) -> int:
    ball_states = min(n, ball * n / nodes)
    ball_acts = min(m, ball * m / nodes)
    local = min(n, float(wider) * n / nodes)
    n_var = T * ball_states + (T + 1) * ball_acts
    n_eq = (T + 1) * local
    return int(8 * _KKT_COPIES * (n_var + n_eq) ** 2)


def _workers(plant: Plant, settings: RunSettings) -> int:
    from mesocircuit.synthesis.workload import AUTO_PARALLEL_COLUMNS

    jobs = settings.n_jobs
    if settings.scheduler is not None:
        return 1  # the columns are solved on the Dask workers, not here
    if jobs is None:
        jobs = -1 if plant.n_states >= AUTO_PARALLEL_COLUMNS else 1
    return worker_count(jobs, plant.n_states)[0]  # at most the cores and the columns


def estimate_size(plant: Plant, problem: SynthesisProblem, settings: RunSettings | None = None) -> SizeEstimate:
    """Upper-bound estimate from the supports alone (before any solve); `settings` say how many
    processes will hold a KKT system at once."""
    settings = RunSettings() if settings is None else settings
    if problem.T > MAX_HORIZON or problem.method == Method.LQR:
        return _estimate(plant.n_states, plant.n_inputs, plant.n_nodes, problem, settings, None, 0, 1)
    dmax = max_support_radius(problem, plant.n_nodes)
    reach = _neighbourhood_sizes(plant, dmax).astype(float)
    kkt = _kkt_bytes(plant, problem, reach, dmax)
    return _estimate(plant.n_states, plant.n_inputs, plant.n_nodes, problem, settings, reach, kkt,
                     _workers(plant, settings) if settings.solver != "cvxpy" else 1)


def _estimate(n: int, m: int, nodes: int, problem, settings, reach, kkt: int, workers: int) -> SizeEstimate:
    """estimate_size from the sizes alone: `reach` (per node, the nodes within the support radius) and
    `kkt` (one column's dense KKT bytes), `workers` holding one each."""
    T = problem.T
    if T > MAX_HORIZON:
        # beyond what the IR can index; report the size without building anything of length T
        entries = T * n * (n + m)  # Python integers: T may be far beyond float range
        return SizeEstimate(entries, 2 * entries, 3 * entries, 64 * entries, solve_bytes=64 * entries)
    per_state = n / nodes
    per_act = m / nodes
    if problem.method == Method.LQR:
        # a gain per K entry, a link per (reader node, source state) pair (at most one per gain),
        # sensors, actuators and their summers, the plant
        entries = m * n
        blocks = entries + n + 2 * m + entries + 1
        edges = 3 * entries + 2 * n + 2 * m + 1
        dense = 16 * n * n  # the dense DARE
        return SizeEstimate(int(entries), int(blocks), int(edges),
                            int(_WORKING_FACTOR * (blocks * _BLOCK_BYTES + edges * _EDGE_BYTES) + dense),
                            solve_bytes=int(dense + _ENTRY_BYTES * entries))
    pairs = float(reach.sum())                          # (reader node, source node) pairs
    entries = pairs * T * per_state * (per_state + per_act)
    cells = pairs * per_state * T                       # at most one cell per lag per line
    blocks = entries + cells + 4 * n + 2 * m + pairs * per_state
    edges = 2 * entries + cells + 4 * n + 2 * m + 2 * pairs * per_state
    working = _WORKING_FACTOR * (blocks * _BLOCK_BYTES + edges * _EDGE_BYTES)
    kkt = kkt * workers
    return SizeEstimate(int(entries), int(blocks), int(edges), int(working + kkt), synthesis_bytes=int(kkt),
                        solve_bytes=int(_ENTRY_BYTES * entries + kkt))


# the built-in network shapes whose neighbourhoods follow from their sizes (spec/plants.py builds them)
SHAPE_KINDS = ("ring", "chain", "grid")


def shape_balls(kind: str, values, radius: float) -> np.ndarray | None:
    """Per node, how many nodes lie within `radius` hops of a built-in network shape, from its sizes alone
    (nothing is built): exact for a ring, a chain and an open grid; for a torus (periodic grid) the open
    grid's, a lower bound. None for other kinds or sizes that are not plain integers."""
    try:
        if kind in ("ring", "chain"):
            n = int(values["nodes"])
        elif kind == "grid":
            rows = int(values["rows"])
            cols = rows if values.get("cols") is None else int(values["cols"])
            n = rows * cols
        else:
            return None
    except (KeyError, TypeError, ValueError):
        return None
    if n < 2 or n > 10**7:
        return None
    if not np.isfinite(radius) or radius >= n:
        return np.full(n, n, dtype=np.int64)
    r = int(radius)
    if kind == "ring":
        return np.full(n, min(n, 2 * r + 1), dtype=np.int64)
    if kind == "chain":
        i = np.arange(n)
        return np.minimum(i, r) + np.minimum(n - 1 - i, r) + 1
    row, col = np.divmod(np.arange(n), cols)
    balls = np.zeros(n, dtype=np.int64)
    for dx in range(-min(r, rows - 1), min(r, rows - 1) + 1):   # the Manhattan ball, cut by the borders
        inside = (row + dx >= 0) & (row + dx < rows)
        span = r - abs(dx)
        width = np.minimum(col + span, cols - 1) - np.maximum(col - span, 0) + 1
        balls += np.where(inside, width, 0)
    return balls


def check_size_before_building(kind: str, values, problem: SynthesisProblem, settings: RunSettings | None = None,
                               limit: int | None = None) -> SizeEstimate | None:
    """check_size for a built-in network shape (SHAPE_KINDS) from its sizes and the problem alone, before the
    plant exists (building a 10^6-node grid takes minutes and GB); one state per node, an actuator per
    actuated node. The same refusal (and numbers) check_size gives once the plant is built; None when the
    shape is not one whose neighbourhoods follow from its sizes."""
    from mesocircuit.synthesis.plant import parse_actuated

    settings = RunSettings() if settings is None else settings
    if kind not in SHAPE_KINDS:
        return None
    dmax = max_support_radius(problem, 2**62) if problem.method != Method.LQR else 0.0
    reach = shape_balls(kind, values, dmax)
    if reach is None:
        return None
    nodes = reach.size
    check_horizon(problem.T)
    if problem.approx_locality is not None:   # as check_size
        from mesocircuit.synthesis.approx_local import check_approx_estimate

        check_approx_estimate(nodes, problem.T)
    try:
        m = int(parse_actuated(values.get("actuated", "even"), nodes).size)
    except InputError:
        return None   # the builder names the key
    workers = 1
    if settings.solver != "cvxpy" and problem.method != Method.LQR:
        from mesocircuit.synthesis.workload import AUTO_PARALLEL_COLUMNS

        jobs = settings.n_jobs
        if settings.scheduler is None:
            jobs = (-1 if nodes >= AUTO_PARALLEL_COLUMNS else 1) if jobs is None else jobs
            workers = worker_count(jobs, nodes)[0]
    kkt = 0
    if problem.method != Method.LQR and problem.T <= MAX_HORIZON:
        wider = shape_balls(kind, values, dmax + 1 if np.isfinite(dmax) else dmax)
        kkt = _kkt_of(nodes, m, nodes, problem.T, float(reach.max(initial=0)), float(wider.max(initial=0)))
    est = _estimate(nodes, m, nodes, problem, settings, reach.astype(float), kkt, workers)
    _refuse(est, problem, limit)
    return est


def _short_int(value: int) -> str:
    text = str(value)
    return text if len(text) <= 15 else f"{text[0]}.{text[1:3]}e{len(text) - 1}"


def check_horizon(T: int) -> None:
    """SizeError when the horizon is beyond what the IR can index (the one place this is checked)."""
    if T > MAX_HORIZON:
        raise SizeError(f"horizon T = {_short_int(T)} is more than the {MAX_HORIZON:,} steps the compiled graph can "
                        f"index (lags are stored as 16-bit integers); shorten the horizon: T = 20 to 50 is "
                        f"typical, and the truncation residual tells whether a longer one is needed")


def check_size(plant: Plant, problem: SynthesisProblem, limit: int | None = None,
               settings: RunSettings | None = None) -> SizeEstimate:
    """Raise SizeError when synthesis cannot fit in `limit` bytes (default: memory available now), or
    the graph bound exceeds what the IR can number. The graph's memory is checked at compile time,
    on the gains that survive the tolerance (check_graph_size)."""
    check_horizon(problem.T)
    if problem.approx_locality is not None:   # one monolithic solve: its own cap, by estimate
        from mesocircuit.synthesis.approx_local import check_approx_estimate

        check_approx_estimate(plant.n_states, problem.T)
    est = estimate_size(plant, problem, settings)
    _refuse(est, problem, limit)
    return est


def _refuse(est: SizeEstimate, problem, limit: int | None) -> None:
    if est.blocks > MAX_BLOCKS or est.edges > MAX_BLOCKS:
        raise SizeError(f"this problem is too large for the graph IR: {est.describe()}, more than the "
                        f"{MAX_BLOCKS:,} blocks or edges it can number; set or lower the locality bound, "
                        f"shorten the horizon (now T = {problem.T}), or split the network")
    limit = available_memory() if limit is None else int(limit)
    if est.solve_bytes > limit:
        raise SizeError(f"this problem is too large for the memory available: {est.describe()}; synthesis "
                        f"alone needs ~{est.solve_bytes / 2**30:.2f} GiB, but only {limit / 2**30:.2f} GiB is "
                        f"available; {', '.join(_hints(problem))}")


def _hints(problem) -> list[str]:
    hints = []
    if problem.locality is None:
        hints.append("set a locality bound (e.g. locality = 2)")
    else:
        hints.append(f"lower the locality (now {problem.locality})")
    hints.append(f"shorten the horizon (now T = {problem.T})")
    hints.append("or split the network")
    return hints


def check_graph_size(problem, blocks: int, edges: int, gains: int, candidates: int, tol: float,
                     limit: int | None = None) -> None:
    """Raise SizeError when the graph about to be built (`blocks`, `edges`, known exactly once the
    compiler has the `gains` above the tolerance and their delay lines) cannot be compiled and
    analysed in `limit` bytes (default: memory available now)."""
    need = _GRAPH_ELEMENT_BYTES * (int(blocks) + int(edges))
    limit = available_memory() if limit is None else int(limit)
    if need > limit:
        raise SizeError(f"the compiled graph is too large for the memory available: {gains:,} of {candidates:,} "
                        f"gains are above the tolerance {tol:g}, giving ~{blocks:,} blocks and ~{edges:,} edges, "
                        f"~{need / 2**30:.2f} GiB to compile and analyse, but only {limit / 2**30:.2f} GiB is "
                        f"available; {', '.join(['raise the compile tolerance (--tol)'] + _hints(problem))}")
