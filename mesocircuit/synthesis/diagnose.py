"""Why a synthesis problem is infeasible, and which single relaxation makes it feasible.

The failing column(s) are re-solved with one parameter relaxed at a time (locality d + 1, ...; faster
communication; shorter actuation / sensing delay; more actuators near the failing node; a longer
horizon or no FIR), each axis until its first success and each over a bounded list of values (a
delay of 10^9 steps costs what a delay of T does), and the relaxation that worked is verified on
every distinct local problem of the relaxed synthesis (column classes). A parameter already at its
limit (d = none, c = inf, a = 0, every node actuated) is never tried or proposed. The result is data
(`Diagnosis`: a stable `cause` string, every relaxation tried with its outcome) carried by
InfeasibleError; `explain()` words it for the CLI.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.arrays import unique
from mesocircuit.core.methods import Method
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["Relaxation", "Diagnosis", "diagnose", "diagnose_unstabilizable", "numerical_remedies", "CAUSES"]

CAUSES = ("uncontrollable_mode", "unstabilizable_mode", "front_unreachable_act_delay",
          "front_unreachable_comm_speed", "locality", "actuator_placement", "comm_speed", "act_delay",
          "sense_delay", "horizon", "unknown")
# at most this many columns are re-solved per relaxation (the failing ones first)
MAX_COLUMNS = 256
# the dense PBH test (uncontrollable modes) runs up to this many states
PBH_LIMIT = 2000
# a relaxation whose local column problem would exceed this many unknowns is not solved
MAX_LOCAL_UNKNOWNS = 6000
_LIMIT_TEXT = {"locality": "d = none", "comm_speed": "c = inf", "act_delay": "a = 0", "sense_delay": "s = 0",
               "actuated": "every node is actuated"}
# at most this many shorter actuation / sensing delays are tried (see shorter_delays)
MAX_DELAY_TRIES = 8
_SPEEDS = (0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)


@dataclass(frozen=True)
class Relaxation:
    """One re-solve: `parameter` set to `value` (JSON-able), and whether that made it `feasible`."""

    parameter: str       # locality, comm_speed, act_delay, sense_delay, actuated, horizon, fir
    value: object
    feasible: bool
    detail: str = ""
    skipped: bool = False      # not solved: its local problem would be too large

    @property
    def label(self) -> str:
        v = self.value
        if self.parameter == "locality":
            return "d = none" if v is None else f"d = {v}"
        if self.parameter == "comm_speed":
            return "c = inf" if v is None else f"c = {v:g}"
        if self.parameter == "act_delay":
            return f"a = {v}"
        if self.parameter == "sense_delay":
            return f"s = {v} (--sense-delay {v})"
        if self.parameter == "horizon":
            return f"T = {v}"
        if self.parameter == "fir":
            return "drop fir (truncated horizon)"
        return f"actuators also at nodes {list(v)}"

    def to_dict(self) -> dict:
        value = list(self.value) if isinstance(self.value, tuple) else self.value
        return {"parameter": self.parameter, "value": value, "feasible": self.feasible, "detail": self.detail,
                "skipped": self.skipped}


class RemedyText:
    """What every infeasibility diagnosis (state and output feedback) says about its relaxations: the
    checked-feasible ones are the remedies; `tried` holds objects with `label` and `feasible`."""

    @property
    def remedies(self) -> tuple:
        return tuple(r for r in self.tried if r.feasible)

    def remedy_text(self) -> str:
        if not self.remedies:
            return "no single relaxation made it feasible; relax several constraints at once"
        return ", or ".join(f"{r.label} (checked: {getattr(r, 'checked', 'feasible')})" for r in self.remedies)


@dataclass(frozen=True)
class Diagnosis(RemedyText):
    cause: str                  # one of CAUSES: stable, for sweeps to record
    explanation: str
    column: int
    node: int
    tried: tuple = ()
    at_limit: tuple = ()        # parameters not relaxed because they are already at their limit

    def explain(self) -> str:
        lines = [f"cause [{self.cause}]: {self.explanation}", f"try: {self.remedy_text()}"]
        failed = {}
        for r in self.tried:
            if not r.feasible and not r.skipped:
                failed.setdefault(r.parameter, []).append(r.label)
        if failed:
            groups = [labels[0] + "".join(", " + lab.split(" = ", 1)[-1] for lab in labels[1:])
                      if all(" = " in lab for lab in labels) else ", ".join(labels) for labels in failed.values()]
            lines.append("tried without success: " + "; ".join(groups))
        skipped = [r.label for r in self.tried if r.skipped]
        if skipped:
            lines.append("not tried (local problem too large): " + ", ".join(skipped))
        if self.at_limit:
            lines.append("already at the limit: " + ", ".join(_LIMIT_TEXT[p] for p in self.at_limit))
        return "\n  ".join(lines)

    def to_dict(self) -> dict:
        return {"cause": self.cause, "explanation": self.explanation, "column": self.column, "node": self.node,
                "remedies": [r.to_dict() for r in self.remedies], "tried": [r.to_dict() for r in self.tried],
                "at_limit": list(self.at_limit)}


# ------------------------------------------------------------------ feasibility of columns

def _adjacency(plant: Plant, directed: bool = False) -> sp.csr_array:
    """The node graph locality counts hops on: the topology, or the plant's couplings u -> v (directed)."""
    from mesocircuit.synthesis.hops import coupling_adjacency, node_adjacency

    return (coupling_adjacency(plant) if directed else node_adjacency(plant.topology)).astype(float)


def _local_hops(plant: Plant, nodes: np.ndarray, radius: float, directed: bool = False) -> sp.csr_array:
    """Node hop table (hop + 1 stored) with rows only for `nodes` (the sources), within `radius` hops."""
    from scipy.sparse.csgraph import dijkstra

    n = plant.n_nodes
    adj = _adjacency(plant, directed)
    limit = np.inf if not np.isfinite(radius) else float(radius) + 0.5
    dist = dijkstra(adj, unweighted=True, indices=nodes, limit=limit)
    rows, cols = np.nonzero(np.isfinite(dist))
    table = sp.csr_array((dist[rows, cols].astype(np.int32) + 1, (nodes[rows], cols)), shape=(n, n))
    table.sort_indices()
    return table


def first_infeasible(plant: Plant, problem: SynthesisProblem, columns) -> int | None:
    """The first of `columns` whose local problem is infeasible (None: all are feasible)."""
    bad = infeasible_columns(plant, problem, columns, first_only=True)
    return bad[0] if bad else None


def infeasible_columns(plant: Plant, problem: SynthesisProblem, columns, first_only: bool = False) -> list:
    """Those of `columns` whose local problems are infeasible (only the first one with `first_only`)."""
    from mesocircuit.core.threads import one_blas_thread

    from mesocircuit.synthesis.columns import ColumnContext, ColumnInfeasible, assemble_column, solve_column_kkt
    from mesocircuit.synthesis.weights import weight_matrices

    columns = np.asarray(list(columns), dtype=np.int64)
    Q, Ru = weight_matrices(plant, problem)
    rmax = float(problem.radius(np.arange(problem.T + 1)).max())
    hops = _local_hops(plant, unique(plant.state_node[columns]), rmax, problem.directed)
    ctx = ColumnContext.build(plant, problem, hops, Q, Ru)
    bad = []
    with one_blas_thread():
        for j in columns:
            try:
                solve_column_kkt(assemble_column(ctx, int(j)))
            except ColumnInfeasible:
                bad.append(int(j))
                if first_only:
                    break
    return bad


def _representatives(plant: Plant, problem: SynthesisProblem) -> np.ndarray:
    """Columns standing for every distinct local problem (all columns when classes do not apply)."""
    from mesocircuit.synthesis.classes import column_classes
    from mesocircuit.synthesis.hops import hop_table
    from mesocircuit.synthesis.weights import weight_matrices

    rmax = float(problem.radius(np.arange(problem.T + 1)).max())
    if not np.isfinite(rmax) or problem.directed:   # classes assume the topology's symmetric balls
        return np.arange(plant.n_states)
    Q, Ru = weight_matrices(plant, problem)
    return column_classes(plant, Q, Ru, rmax, hop_table(plant.topology, rmax + 1)).representative


def _order_near(columns: np.ndarray, first: int) -> np.ndarray:
    rest = columns[columns != first]
    return np.r_[first, rest].astype(np.int64)


# ------------------------------------------------------------------ relaxations

def _candidates(plant: Plant, problem: SynthesisProblem, node: int):
    """(parameter, [(value, plant, problem), ...]) per axis, mildest first; and the axes at their limit."""
    axes, at_limit = [], []
    d, c, a, T = problem.locality, problem.comm_speed, problem.act_delay, problem.T
    if d is None:
        at_limit.append("locality")
    else:
        ecc = _eccentricity(plant, node, problem.directed)
        values = list(range(d + 1, min(ecc, d + 12)))     # d >= eccentricity constrains nothing
        if plant.n_states <= PBH_LIMIT:
            values.append(None)
        axes.append(("locality", [(v, plant, problem.replace(locality=v)) for v in values]))
    if c is None:
        at_limit.append("comm_speed")
    else:
        values = [v for v in _SPEEDS if v > c] + [None]
        axes.append(("comm_speed", [(v, plant, problem.replace(comm_speed=v)) for v in values]))
    if a == 0:
        at_limit.append("act_delay")
    else:
        axes.append(("act_delay", [(v, plant, problem.replace(act_delay=v)) for v in shorter_delays(a, T)]))
    s = getattr(problem, "sense_delay", None)
    if s is not None:
        if s == 0:
            at_limit.append("sense_delay")
        else:
            axes.append(("sense_delay", [(v, plant, problem.replace(sense_delay=v)) for v in shorter_delays(s, T)]))
    missing = np.setdiff1d(np.arange(plant.n_nodes), plant.actuated_nodes)
    if missing.size == 0:
        at_limit.append("actuated")
    elif np.isscalar(problem.input_weight):
        axes.append(("actuated", [(tuple(int(v) for v in shell), _with_actuators(plant, shell), problem)
                                  for shell in _actuator_shells(plant, node, missing)]))
    if problem.fir:
        horizons = sorted({T + 1, T + 2, T + 4, T + 8, 2 * T, 4 * T})
        axes.append(("horizon", [(v, plant, problem.replace(horizon=v)) for v in horizons]))
        axes.append(("fir", [(False, plant, problem.replace(fir=False))]))
    return axes, at_limit


def shorter_delays(delay: int, horizon: int) -> list:
    """The shorter delays (actuation a or sensing s) worth trying, mildest first: at most
    MAX_DELAY_TRIES values, whatever `delay` is. Every delay >= T + 1 constrains R(k), M(k) (k <= T)
    the same way (nothing crosses a link, no actuator acts), so the mildest is min(delay - 1, T);
    below it the steps back off geometrically (1, 2, 4, ... shorter) down to 0."""
    top = min(int(delay) - 1, int(horizon))
    if top < 0:
        return []
    values, step = [top], 1
    while values[-1] > 0 and len(values) < MAX_DELAY_TRIES - 1:
        values.append(max(0, top - step))
        step *= 2
    if values[-1] != 0:
        values.append(0)
    return values


def _hops_from(plant: Plant, node: int, directed: bool = False) -> np.ndarray:
    """Hop distance from `node` to every node (inf: another component, or unreachable along couplings)."""
    from scipy.sparse.csgraph import dijkstra

    return dijkstra(_adjacency(plant, directed), unweighted=True, indices=[node])[0]


def _eccentricity(plant: Plant, node: int, directed: bool = False) -> int:
    dist = _hops_from(plant, node, directed)
    return int(dist[np.isfinite(dist)].max(initial=0))


def _actuator_shells(plant: Plant, node: int, missing: np.ndarray) -> list:
    """Unactuated nodes within h hops of `node`, h = 0, 1, ... (each list a strict superset)."""
    dist = _hops_from(plant, node)
    shells, seen = [], 0
    for h in unique(dist[missing][np.isfinite(dist[missing])]):
        shell = np.sort(missing[dist[missing] <= h])
        if shell.size > seen:
            shells.append(shell)
            seen = shell.size
        if len(shells) >= 6:
            break
    return shells


def _with_actuators(plant: Plant, nodes) -> Plant:
    """The plant with one more actuator on every state of each of `nodes`."""
    states = np.flatnonzero(np.isin(plant.state_node, nodes))
    extra = sp.csr_array((np.ones(states.size), (states, np.arange(states.size))),
                         shape=(plant.n_states, states.size))
    B = sp.hstack([plant.B, extra], format="csr")
    act = np.r_[plant.actuator_node, plant.state_node[states]]
    return Plant(A=plant.A, B=B, state_node=plant.state_node, actuator_node=act, topology=plant.topology,
                 name=plant.name)


def _local_unknowns(plant: Plant, problem: SynthesisProblem, column: int) -> int:
    """Unknowns of the column's local problem: (T + 1) x (states + actuators within the largest radius)."""
    rmax = float(problem.radius(np.arange(problem.T + 1)).max())
    node = np.asarray([plant.state_node[column]])
    ball = _local_hops(plant, node, rmax, problem.directed).indices
    inside = np.isin(plant.state_node, ball).sum() + np.isin(plant.actuator_node, ball).sum()
    return int((problem.T + 1) * inside)


def _verify(plant: Plant, problem: SynthesisProblem, failing: list) -> tuple[bool, str]:
    """Feasible on the failing columns and on every distinct local problem of the relaxed synthesis,
    by the same verdict (columns.solve_column_kkt) as the synthesis itself."""
    from mesocircuit.synthesis.columns import ColumnNumericalFailure

    try:
        bad = first_infeasible(plant, problem, failing)
        if bad is not None:
            return False, f"column {bad} still infeasible"
        reps = _representatives(plant, problem)
        checked = reps[:MAX_COLUMNS]
        bad = first_infeasible(plant, problem, checked)
    except ColumnNumericalFailure as exc:
        return False, f"not decided: numerical failure ({exc})"
    if bad is not None:
        return False, f"column {bad} becomes infeasible instead"
    if checked.size < reps.size:
        return True, f"checked on {checked.size} of {reps.size} distinct columns"
    return True, "checked on every distinct column"


# ------------------------------------------------------------------ the diagnosis

def diagnose(plant: Plant, problem: SynthesisProblem, column: int, solved_remedies=None) -> Diagnosis:
    """Diagnose an infeasible SLS / M-Design problem whose column `column` failed. `solved_remedies`
    (plant, problem) -> Relaxations adds the remedies that only a whole synthesis can check (synthesis
    passes approximate localization's, approx_local.approx_remedy: this module solves no problem itself,
    so it needs nothing of solve.py)."""
    node = int(plant.state_node[column])
    try:
        reps = _representatives(plant, problem)
    except MemoryError:  # pragma: no cover - classes are bounded; be safe
        reps = np.arange(plant.n_states)
    probe = _order_near(np.asarray(reps[:MAX_COLUMNS]), column)
    failing = infeasible_columns(plant, problem, probe) or [column]
    stuck = []
    if problem.fir and plant.n_states <= PBH_LIMIT:
        stuck = [lam for lam in uncontrollable_modes(plant) if abs(lam) > 1e-9]
    axes, at_limit = _candidates(plant, problem, node)
    tried = []
    for parameter, options in axes:
        if parameter == "horizon" and stuck:
            continue  # no horizon ends an uncontrollable mode's response (long ones only hide it in round-off)
        for value, p2, q2 in options:
            size = _local_unknowns(p2, q2, failing[0])
            if size > MAX_LOCAL_UNKNOWNS:
                tried.append(Relaxation(parameter, value, False, f"{size} unknowns per column", skipped=True))
                continue
            ok, detail = _verify(p2, q2, failing)
            unstable = [lam for lam in stuck if abs(lam) >= 1.0 - 1e-9]
            if ok and parameter == "fir" and unstable:
                ok, detail = False, (f"synthesis succeeds, but the uncontrollable mode {_complex(unstable[0])} "
                                     f"stays unstable, so the implemented loop cannot be stable")
            tried.append(Relaxation(parameter, value, ok, detail))
            if ok:
                break
    if solved_remedies is not None:
        tried.extend(solved_remedies(plant, problem))
    cause, explanation = _cause(plant, problem, column, node, tried, stuck)
    return Diagnosis(cause=cause, explanation=explanation, column=column, node=node, tried=tuple(tried),
                     at_limit=tuple(at_limit))


def numerical_remedies(plant: Plant, problem: SynthesisProblem, column: int) -> tuple:
    """The relaxations (diagnose's axes, mildest first, each until its first success) under which a problem
    that failed numerically at `column` solves: every distinct local problem meets its constraints by the
    synthesis's own verdict (`_verify`). A numerical failure has no infeasibility to explain, so these are
    the only advice that is known to work."""
    node = int(plant.state_node[column])
    axes, _ = _candidates(plant, problem, node)
    tried = []
    for parameter, options in axes:
        for value, p2, q2 in options:
            size = _local_unknowns(p2, q2, column)
            if size > MAX_LOCAL_UNKNOWNS:
                tried.append(Relaxation(parameter, value, False, f"{size} unknowns per column", skipped=True))
                continue
            ok, detail = _verify(p2, q2, [column])
            if parameter == "locality" and value is None and plant.is_connected() and not problem.directed:
                # d = none is reached at the network's diameter: name the finite locality a user would set
                import networkx as nx

                value, detail = nx.diameter(plant.topology), detail + "; the network's diameter, no bound at all"
            tried.append(Relaxation(parameter, value, ok, detail))
            if ok:
                break
    return tuple(tried)


def plant_speed(plant: Plant) -> int:
    """Hops per step the plant spreads a disturbance: the largest hop between nodes A couples."""
    A = sp.coo_array(plant.A)
    u, v = plant.state_node[A.row], plant.state_node[A.col]
    cross = u != v
    if not np.any(cross):
        return 0
    pairs = np.unique(np.c_[u[cross], v[cross]], axis=0)
    if all(plant.topology.has_edge(int(p), int(q)) for p, q in pairs[:10_000]):
        return 1
    from scipy.sparse.csgraph import shortest_path

    from mesocircuit.synthesis.hops import node_adjacency

    src = unique(pairs[:, 0])
    dist = shortest_path(node_adjacency(plant.topology).astype(float), unweighted=True, indices=src)
    hops = dist[np.searchsorted(src, pairs[:, 0]), pairs[:, 1]]
    return int(hops[np.isfinite(hops)].max(initial=1))


def front_reachable(comm_speed, act_delay: int, speed: int, horizon: int) -> bool:
    """Can the controller's reach floor(c (k - a)) ever catch the disturbance front s k (k < T)?"""
    if comm_speed is None or speed == 0:
        return True
    k = np.arange(1, max(horizon, 2))
    reach = np.floor(comm_speed * (k - act_delay) + 1e-9)
    return bool(np.any(reach >= speed * k))


def _cause(plant, problem, column, node, tried, stuck) -> tuple[str, str]:
    works = {r.parameter for r in tried if r.feasible}
    binding_locality = [r for r in tried if r.parameter == "locality" and r.value is not None]
    c, a = problem.comm_speed, problem.act_delay
    if stuck:
        lam = max(stuck, key=abs)
        if abs(lam) >= 1.0 - 1e-9:
            return "unstabilizable_mode", (
                f"the mode with eigenvalue {_complex(lam)} (|lambda| >= 1) is uncontrollable: no actuator reaches "
                f"it, so neither FIR nor any stable truncated design exists (first failing column: state {column} "
                f"at node {node})")
        return "uncontrollable_mode", (
            f"FIR was requested but the mode with eigenvalue {_complex(lam)} is uncontrollable: the actuators "
            f"cannot reach it, so no response can end in finite time (first failing column: state {column} "
            f"at node {node})")
    s = plant_speed(plant)
    if not any(r.feasible for r in binding_locality) and not front_reachable(c, a, s, problem.T):
        c_text = "inf" if c is None else f"{c:g}"
        lead = "no finite locality helps: " if problem.locality is not None else ""
        why = (f"{lead}with a = {a} and c = {c_text} the disturbance front is never reached (the "
               f"plant spreads {s} hop{'s' if s > 1 else ''} per step; the controller may act floor(c (k - a)) hops out "
               f"at step k, behind the front at {'' if s == 1 else s}k hops), so the disturbance at state {column} (node {node}) always outruns "
               f"the region the controller may act on")
        if c is not None and c < s:
            return "front_unreachable_comm_speed", why + f"; communication is slower than the plant ({c_text} < {s})"
        return "front_unreachable_act_delay", why + f"; the actuation delay a = {a} keeps the controller behind"
    d = "none" if problem.locality is None else problem.locality
    where = f"for a disturbance at state {column} (node {node})"
    s_delay = getattr(problem, "sense_delay", 0)
    first = s_delay + (0 if problem.method == Method.MDESIGN else 1)
    for parameter, cause, text in (
            ("sense_delay", "sense_delay", f"with sensing delay s = {s_delay} an actuator can act on a disturbance "
                                           f"only from M({first}) on (later across links), and by then the "
                                           f"disturbance at state {column} has spread beyond the locality d = {d} "
                                           f"around node {node}"),
            ("locality", "locality", f"locality d = {d} is too tight for the actuator placement around node {node}"),
            ("horizon", "horizon", f"the horizon T = {problem.T} is too short to bring the response to zero (FIR) "
                                   f"{where}"),
            ("comm_speed", "comm_speed", f"communication at c = {c} hops per step is too slow {where}"),
            ("act_delay", "act_delay", f"the actuation delay a = {a} is too long {where}"),
            ("actuated", "actuator_placement", f"no actuator within reach can stop the disturbance at state "
                                               f"{column} (node {node}) before it leaves the allowed region"),
            ("fir", "horizon", f"no response that ends within T = {problem.T} steps exists {where}")):
        if parameter in works:
            return cause, text
    return "unknown", f"no single relaxation that was tried makes the problem feasible {where}"


def _complex(lam: complex) -> str:
    return f"{lam.real:.4g}" + ("" if abs(lam.imag) < 1e-12 else f"{lam.imag:+.4g}j")


def uncontrollable_modes(plant: Plant, unstable_only: bool = False) -> list:
    """Eigenvalues lambda of A with rank [A - lambda I, B] < n (PBH test); dense, small plants only."""
    A, B = plant.dense_A(), plant.dense_B()
    n = A.shape[0]
    modes = []
    for lam in unique(np.round(np.linalg.eigvals(A), 10)):
        if unstable_only and abs(lam) < 1.0 - 1e-9:
            continue
        pbh = np.hstack([A - lam * np.eye(n), B])
        if np.linalg.matrix_rank(pbh, tol=1e-8 * max(1.0, np.abs(pbh).max())) < n:
            modes.append(complex(lam))
    return modes


def _mode_nodes(plant: Plant, lam: complex) -> np.ndarray:
    """Nodes where the left eigenvector of the uncontrollable mode `lam` lives (|w| above 1e-6 of its max)."""
    A = plant.dense_A()
    vals, vecs = np.linalg.eig(A.T)
    w = np.abs(vecs[:, int(np.argmin(np.abs(vals - lam)))])
    return unique(plant.state_node[w > 1e-6 * w.max()])


def diagnose_unstabilizable(plant: Plant, problem: SynthesisProblem) -> Diagnosis:
    """LQR without a stabilizing solution: the unstable uncontrollable mode and the actuators that fix it."""
    modes = uncontrollable_modes(plant, unstable_only=True) if plant.n_states <= PBH_LIMIT else []
    if not modes:
        return Diagnosis("unknown", "the Riccati equation has no stabilizing solution, but no unstable "
                         "uncontrollable mode was found (a numerical failure?)", 0, 0)
    lam = max(modes, key=abs)
    nodes = _mode_nodes(plant, lam)
    nodes = nodes[~np.isin(nodes, plant.actuated_nodes)]
    tried = []
    for count in sorted({1, max(1, nodes.size // 2), nodes.size}):
        extra = nodes[:count]
        p2 = _with_actuators(plant, extra)
        ok = not uncontrollable_modes(p2, unstable_only=True)
        tried.append(Relaxation("actuated", tuple(int(v) for v in extra), ok,
                                "stabilizable" if ok else "an unstable mode is still unreachable"))
        if ok:
            break
    return Diagnosis("unstabilizable_mode",
                     f"the mode with eigenvalue {_complex(lam)} (|lambda| = {abs(lam):.4g} >= 1) is not reachable "
                     f"from the actuators; it lives on nodes {nodes.tolist()[:12]}", 0, int(nodes[0]) if nodes.size else 0,
                     tried=tuple(tried), at_limit=() if nodes.size else ("actuated",))
