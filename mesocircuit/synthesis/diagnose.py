"""Why a synthesis problem is infeasible, and which single relaxation makes it feasible.

The failing column(s) are re-solved with one parameter relaxed at a time (locality d + 1, ...; faster
communication; shorter actuation / sensing delay; more actuators near the failing node; a longer
horizon or no FIR), each axis until its first success and each over a bounded list of values (a
delay of 10^9 steps costs what a delay of T does), and the relaxation that worked is verified on
every distinct local problem of the relaxed synthesis (column classes). A parameter already at its
limit (d = none, c = inf, a = 0, every node actuated) is never tried or proposed. The result is data
(`Diagnosis`: a stable `cause` string, every relaxation tried with its outcome) carried by
InfeasibleError; `explain()` words it for the CLI. The relaxations and their verdict are in relaxations.py,
the uncontrollable modes and the disturbance front in controllability.py.
"""

from __future__ import annotations

import numpy as np

from mesocircuit.core.methods import Method
from mesocircuit.synthesis.controllability import (PBH_LIMIT, complex_text, front_reachable, plant_speed,
                                                   uncontrollable_modes)
from mesocircuit.synthesis.diagnosis import Diagnosis, Relaxation
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem
from mesocircuit.synthesis.relaxations import (MAX_COLUMNS, MAX_LOCAL_UNKNOWNS, infeasible_columns, local_unknowns,
                                               relaxation_axes, representative_columns, verify_relaxation)

__all__ = ["diagnose", "numerical_remedies"]


def _order_near(columns: np.ndarray, first: int) -> np.ndarray:
    rest = columns[columns != first]
    return np.r_[first, rest].astype(np.int64)


def diagnose(plant: Plant, problem: SynthesisProblem, column: int, solved_remedies=None) -> Diagnosis:
    """Diagnose an infeasible SLS / M-Design problem whose column `column` failed. `solved_remedies`
    (plant, problem) -> Relaxations adds the remedies that only a whole synthesis can check (synthesis
    passes approximate localization's, approx_local.approx_remedy: this module solves no problem itself,
    so it needs nothing of solve.py)."""
    node = int(plant.state_node[column])
    try:
        reps = representative_columns(plant, problem)
    except MemoryError:  # pragma: no cover - classes are bounded; be safe
        reps = np.arange(plant.n_states)
    probe = _order_near(np.asarray(reps[:MAX_COLUMNS]), column)
    failing = infeasible_columns(plant, problem, probe) or [column]
    stuck = []
    if problem.fir and plant.n_states <= PBH_LIMIT:
        stuck = [lam for lam in uncontrollable_modes(plant) if abs(lam) > 1e-9]
    axes, at_limit = relaxation_axes(plant, problem, node)
    tried = []
    for parameter, options in axes:
        if parameter == "horizon" and stuck:
            continue  # no horizon ends an uncontrollable mode's response (long ones only hide it in round-off)
        for value, p2, q2 in options:
            size = local_unknowns(p2, q2, failing[0])
            if size > MAX_LOCAL_UNKNOWNS:
                tried.append(Relaxation(parameter, value, False, f"{size} unknowns per column", skipped=True))
                continue
            ok, detail = verify_relaxation(p2, q2, failing)
            unstable = [lam for lam in stuck if abs(lam) >= 1.0 - 1e-9]
            if ok and parameter == "fir" and unstable:
                ok, detail = False, (f"synthesis succeeds, but the uncontrollable mode {complex_text(unstable[0])} "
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
    synthesis's own verdict (`verify_relaxation`). A numerical failure has no infeasibility to explain, so these are
    the only advice that is known to work."""
    node = int(plant.state_node[column])
    axes, _ = relaxation_axes(plant, problem, node)
    tried = []
    for parameter, options in axes:
        for value, p2, q2 in options:
            size = local_unknowns(p2, q2, column)
            if size > MAX_LOCAL_UNKNOWNS:
                tried.append(Relaxation(parameter, value, False, f"{size} unknowns per column", skipped=True))
                continue
            ok, detail = verify_relaxation(p2, q2, [column])
            if parameter == "locality" and value is None and plant.is_connected() and not problem.directed:
                # d = none is reached at the network's diameter: name the finite locality a user would set
                import networkx as nx

                value, detail = nx.diameter(plant.topology), detail + "; the network's diameter, no bound at all"
            tried.append(Relaxation(parameter, value, ok, detail))
            if ok:
                break
    return tuple(tried)


def _cause(plant, problem, column, node, tried, stuck) -> tuple[str, str]:
    works = {r.parameter for r in tried if r.feasible}
    binding_locality = [r for r in tried if r.parameter == "locality" and r.value is not None]
    c, a = problem.comm_speed, problem.act_delay
    if stuck:
        lam = max(stuck, key=abs)
        if abs(lam) >= 1.0 - 1e-9:
            return "unstabilizable_mode", (
                f"the mode with eigenvalue {complex_text(lam)} (|lambda| >= 1) is uncontrollable: no actuator reaches "
                f"it, so neither FIR nor any stable truncated design exists (first failing column: state {column} "
                f"at node {node})")
        return "uncontrollable_mode", (
            f"FIR was requested but the mode with eigenvalue {complex_text(lam)} is uncontrollable: the actuators "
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
