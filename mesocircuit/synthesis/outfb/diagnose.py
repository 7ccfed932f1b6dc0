"""Why an output-feedback problem (conventions section 9) is infeasible, and which single relaxation makes
it feasible, checked by solving the relaxed problem: sense more nodes (around the equations that fail),
a wider locality, faster communication, a shorter actuation / sensing delay, more actuators, a longer
horizon or no FIR. Each relaxation is re-solved by compile's own path and verdict (one feasibility rule
for both, as synthesis/diagnose.py has for state feedback), so only relaxations that compile are offered
as remedies and every one "tried without success" is infeasible; a parameter at its limit is never tried.
The result (`OutputFeedbackDiagnosis`) is carried by InfeasibleError.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesocircuit.core.errors import InfeasibleError
from mesocircuit.synthesis.diagnosis import RemedyText

__all__ = ["OutputFeedbackRelaxation", "OutputFeedbackDiagnosis", "diagnose_output_feedback", "trouble_nodes",
           "relax", "MAX_RESOLVES", "CHECK_LIMIT"]

# at most this many relaxed problems are solved per diagnosis
MAX_RESOLVES = 14
# above this many states no relaxation is re-solved (each re-solve is a whole synthesis)
CHECK_LIMIT = 4000
_SPEEDS = (0.5, 1.0, 2.0, 4.0)
_LIMIT_TEXT = {"locality": "d = none", "comm_speed": "c = inf", "act_delay": "a = 0", "sense_delay": "s = 0",
               "sensed": "every node is sensed", "actuated": "every node is actuated"}


@dataclass(frozen=True)
class OutputFeedbackRelaxation:
    """One re-solve: `parameter` set to `value`, and whether the relaxed problem was `feasible`."""

    parameter: str   # sensed, locality, comm_speed, act_delay, sense_delay, actuated, horizon, fir
    value: object
    feasible: bool

    @property
    def label(self) -> str:
        v = self.value
        if self.parameter == "sensed":
            return "sense more nodes: also at " + ", ".join(str(int(x)) for x in v)
        if self.parameter == "actuated":
            return "actuators also at nodes " + ", ".join(str(int(x)) for x in v)
        if self.parameter == "locality":
            return "locality d = none" if v is None else f"locality d = {v}"
        if self.parameter == "comm_speed":
            return "comm speed c = inf" if v is None else f"comm speed c = {v:g}"
        if self.parameter == "act_delay":
            return f"actuation delay a = {v}"
        if self.parameter == "sense_delay":
            return f"sensing delay s = {v}"
        if self.parameter == "horizon":
            return f"horizon T = {v}"
        return "drop fir (truncated horizon)"

    def to_dict(self) -> dict:
        value = [int(x) for x in self.value] if isinstance(self.value, tuple) else self.value
        return {"parameter": self.parameter, "value": value, "feasible": self.feasible}


@dataclass(frozen=True)
class OutputFeedbackDiagnosis(RemedyText):
    cause: str            # "sensing", "locality", "comm_speed", "act_delay", "sense_delay", "actuator_placement",
                          # "horizon" or "unknown"
    explanation: str
    nodes: tuple          # nodes where the constraints fail (largest least-squares residuals)
    tried: tuple = ()
    at_limit: tuple = ()
    unchecked: str = ""   # why nothing was re-solved, when so

    def explain(self) -> str:
        lines = [f"cause [{self.cause}]: {self.explanation}", f"try: {self.remedy_text()}"]
        failed = [r.label for r in self.tried if not r.feasible]
        if failed:
            lines.append("tried without success: " + "; ".join(failed))
        if self.at_limit:
            lines.append("already at the limit: " + ", ".join(_LIMIT_TEXT[p] for p in self.at_limit))
        if self.unchecked:
            lines.append(self.unchecked)
        return "\n  ".join(lines)

    def to_dict(self) -> dict:
        return {"cause": self.cause, "explanation": self.explanation, "nodes": list(self.nodes),
                "remedies": [r.to_dict() for r in self.remedies], "tried": [r.to_dict() for r in self.tried],
                "at_limit": list(self.at_limit)}


_CAUSE_OF = {"sensed": "sensing", "locality": "locality", "comm_speed": "comm_speed", "act_delay": "act_delay",
             "sense_delay": "sense_delay", "actuated": "actuator_placement", "horizon": "horizon", "fir": "horizon"}
_EXPLAIN = {
    "sensing": "with these sensors no controller within the supports meets section 9's constraints "
               "(more sensors do, checked below)",
    "locality": "the locality bound d is too tight for these sensors and actuators",
    "comm_speed": "communication is too slow for the supports to reach what the constraints need",
    "act_delay": "the actuation delay keeps information local for too long",
    "sense_delay": "the sensing delay holds M and L at zero for too long",
    "actuator_placement": "the actuators are too sparse for a local closed loop",
    "horizon": "no finite (FIR) response of this length exists",
    "unknown": "no single relaxation tried made the constraints consistent",
}


def trouble_nodes(plant, meas, qp, z, top: float = 1e-3) -> np.ndarray:
    """Nodes of the equations whose least-squares residual is within `top` of the largest: where the
    constraints fail. Column equations (R-M, N-L) name their column's node, row equations their row's."""
    res = np.abs(qp.C @ z - qp.b)
    worst = float(res.max(initial=0.0))
    if worst == 0:
        return np.zeros(0, dtype=np.int64)
    bad = np.flatnonzero(res >= top * worst)
    fam, row, col = qp.eq_family[bad], qp.eq_row[bad], qp.eq_col[bad]
    nodes = np.empty(bad.size, dtype=np.int64)
    state_col = (fam == 0) | (fam == 4)
    nodes[state_col] = plant.state_node[col[state_col]]
    sens_col = fam == 1
    nodes[sens_col] = meas.sensor_node[col[sens_col]]
    rows_state = fam == 2
    nodes[rows_state] = plant.state_node[row[rows_state]]
    rows_act = fam == 3
    nodes[rows_act] = plant.actuator_node[row[rows_act]]
    return np.unique(nodes)


def _feasible(plant, problem, meas) -> bool:
    """compile's verdict (outfb/dispatch.feasible: the solver "auto" path, whose "infeasible" is the exact
    sparse solve's): a remedy offered here compiles, a relaxation "tried without success" does not."""
    from mesocircuit.synthesis.outfb.dispatch import feasible

    return feasible(plant, problem, meas)


def _hops_from(plant, nodes) -> np.ndarray:
    from scipy.sparse.csgraph import dijkstra

    dist = dijkstra(plant.adjacency.astype(float), unweighted=True, indices=np.asarray(nodes))
    return dist.min(axis=0) if dist.ndim == 2 else dist


def _sensor_shells(plant, meas, trouble) -> list:
    """Unsensed nodes within h hops of the failing nodes, h = 0, 1, ... (strict supersets), then all."""
    sensed = np.zeros(plant.n_nodes, dtype=bool)
    sensed[meas.sensor_node] = True
    missing = np.flatnonzero(~sensed)
    if missing.size == 0:
        return []
    dist = _hops_from(plant, trouble) if len(trouble) else np.zeros(plant.n_nodes)
    shells, seen = [], 0
    for h in np.unique(dist[missing][np.isfinite(dist[missing])]):
        shell = np.sort(missing[dist[missing] <= h])
        if shell.size > seen:
            shells.append(shell)
            seen = shell.size
        if len(shells) >= 4:
            break
    if seen < missing.size:
        shells.append(missing)
    return shells


def _with_sensors(plant, meas, nodes):
    """The measurement with every state of each of `nodes` sensed as well (noise levels kept)."""
    import scipy.sparse as sp

    from mesocircuit.synthesis.outfb.measurement import Measurement

    chosen = np.zeros(plant.n_nodes, dtype=bool)
    chosen[np.asarray(nodes)] = True
    states = np.flatnonzero(chosen[plant.state_node])
    extra = sp.csr_array((np.ones(states.size), (np.arange(states.size), states)), shape=(states.size, plant.n_states))
    return Measurement(C=sp.vstack([meas.C, extra], format="csr"),
                       sensor_node=np.r_[meas.sensor_node, plant.state_node[states]],
                       sigma_w=meas.sigma_w, sigma_v=meas.sigma_v, sensed=meas.sensed)


def relax(plant, problem, meas, parameter: str, value):
    """(plant, problem, measurement) with one relaxation applied: `parameter` (as in
    OutputFeedbackRelaxation) set to `value`; "sensed" and "actuated" add the nodes in `value`."""
    from mesocircuit.synthesis.plant import with_actuators

    if parameter == "sensed":
        return plant, problem, _with_sensors(plant, meas, value)
    if parameter == "actuated":
        return with_actuators(plant, value), problem, meas
    key = {"locality": "locality", "comm_speed": "comm_speed", "act_delay": "act_delay",
           "sense_delay": "sense_delay", "horizon": "horizon", "fir": "fir"}.get(parameter)
    if key is None:
        raise ValueError(f"unknown relaxation parameter {parameter!r}")
    return plant, problem.replace(**{key: value}), meas


def _candidates(plant, problem, meas, trouble):
    """(parameter, [value, ...]) per axis, mildest first; and the axes at their limit."""
    from mesocircuit.synthesis.relaxations import actuator_shells

    axes, at_limit = [], []
    shells = _sensor_shells(plant, meas, trouble)
    if shells:
        axes.append(("sensed", [tuple(int(v) for v in s) for s in shells]))
    else:
        at_limit.append("sensed")
    d, c, a, s = problem.locality, problem.comm_speed, problem.act_delay, problem.sense_delay
    if d is None:
        at_limit.append("locality")
    else:
        axes.append(("locality", [d + 1, d + 2, d + 3]))
    if c is None:
        at_limit.append("comm_speed")
    else:
        axes.append(("comm_speed", [x for x in _SPEEDS if x > c] + [None]))
    if a == 0:
        at_limit.append("act_delay")
    else:
        axes.append(("act_delay", list(range(a - 1, -1, -1))))
    if s == 0:
        at_limit.append("sense_delay")
    else:
        axes.append(("sense_delay", list(range(s - 1, -1, -1))))
    missing = np.setdiff1d(np.arange(plant.n_nodes), plant.actuated_nodes)
    if missing.size == 0:
        at_limit.append("actuated")
    elif np.isscalar(problem.input_weight) and len(trouble):
        node = int(trouble[0])
        axes.append(("actuated", [tuple(int(v) for v in sh) for sh in actuator_shells(plant, node, missing)[:3]]))
    if problem.fir:
        T = problem.T
        axes.append(("horizon", [T + 2, 2 * T]))
        axes.append(("fir", [False]))
    return axes, at_limit


def diagnose_output_feedback(plant, problem, meas, residual: float, qp=None, z=None) -> InfeasibleError:
    """An InfeasibleError whose diagnosis names the cause (the first axis whose relaxation worked, the
    sensors first) and only remedies checked by a full re-solve."""
    trouble = trouble_nodes(plant, meas, qp, z) if qp is not None and z is not None else np.zeros(0, np.int64)
    axes, at_limit = _candidates(plant, problem, meas, trouble)
    tried, unchecked = [], ""
    if plant.n_states > CHECK_LIMIT:
        unchecked = (f"no relaxation was re-solved ({plant.n_states} states > {CHECK_LIMIT}); diagnose a smaller "
                     f"piece of the network")
    else:
        budget = MAX_RESOLVES
        for parameter, options in axes:
            for value in options:  # each axis until its first success
                if budget == 0:
                    break
                budget -= 1
                ok = _feasible(*relax(plant, problem, meas, parameter, value))
                tried.append(OutputFeedbackRelaxation(parameter, value, ok))
                if ok:
                    break
    remedies = [r for r in tried if r.feasible]
    cause = _CAUSE_OF[remedies[0].parameter] if remedies else "unknown"
    diagnosis = OutputFeedbackDiagnosis(cause=cause, explanation=_EXPLAIN[cause],
                                        nodes=tuple(int(v) for v in trouble), tried=tuple(tried),
                                        at_limit=tuple(at_limit), unchecked=unchecked)
    where = f" (they fail at nodes {', '.join(str(int(v)) for v in trouble[:8])}" \
            f"{', ...' if trouble.size > 8 else ''})" if trouble.size else ""
    res = f"; least-squares constraint residual {residual:.3g}" if np.isfinite(residual) else ""
    return InfeasibleError(f"no output-feedback closed loop meets the constraints of conventions section 9{where}{res}",
                           diagnosis=diagnosis)
