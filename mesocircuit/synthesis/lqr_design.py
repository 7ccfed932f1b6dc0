"""LQR as a design (method "lqr"): the static gain from the DARE and its closed loop's impulse response
truncated at the horizon, returned as ClosedLoopMaps like the SLS designs."""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from mesocircuit.core.errors import InfeasibleError, InputError
from mesocircuit.synthesis.lqr import lqr_gain
from mesocircuit.synthesis.maps import ClosedLoopMaps, feasibility_residuals
from mesocircuit.synthesis.hops import node_hops as plant_hops, state_pairs
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["synthesize_lqr"]


def synthesize_lqr(plant: Plant, problem: SynthesisProblem, Q, Ru) -> ClosedLoopMaps:
    """LQR as a design: the DARE's static gain K (u = K x) and the closed loop's impulse response
    R(k) = (A + B K)^(k-1), M(k) = K R(k) truncated at T, as ClosedLoopMaps (every pair allowed).
    InputError above 4000 states (a dense Riccati solve); InfeasibleError, with the diagnosis, when
    the plant cannot be stabilized from its actuators."""
    if plant.n_states > 4000:
        raise InputError(f"LQR needs a dense Riccati solve; {plant.n_states} states is too many for it "
                         f"(O(n^3)); use method 'sls' with a locality bound instead")
    start = time.perf_counter()
    A, B = plant.dense_A(), plant.dense_B()
    try:
        K, X = lqr_gain(A, B, Q.toarray(), Ru.toarray())
    except InfeasibleError as exc:
        from mesocircuit.synthesis.controllability import diagnose_unstabilizable

        raise InfeasibleError(str(exc).split("\n")[0], diagnosis=diagnose_unstabilizable(plant, problem)) from None
    T = problem.T
    Acl = A + B @ K
    R = [np.zeros_like(A)]
    M = [np.zeros((B.shape[1], A.shape[0]))]
    power = np.eye(A.shape[0])
    for _ in range(1, T + 1):
        R.append(power)
        M.append(K @ power)
        power = Acl @ power
    Rs = tuple(sp.csr_array(r) for r in R)
    Ms = tuple(sp.csr_array(m) for m in M)
    feas, delta = feasibility_residuals(plant, Rs, Ms, fir=False)
    node_hops = plant_hops(plant, None)
    elapsed = time.perf_counter() - start
    cost = float(np.trace(X))
    return ClosedLoopMaps(
        plant=plant, problem=problem, R=Rs, M=Ms,
        state_hops=state_pairs(node_hops, plant.state_node, plant.state_node, full=True),
        actuator_hops=state_pairs(node_hops, plant.actuator_node, plant.state_node, full=True),
        radius=np.full(T + 1, np.inf), h2_cost=cost, lqr_cost=cost, feasibility_residual=feas,
        residual=delta, K=K, solver="dare", status="optimal", solve_time=elapsed,
        lqr_method="dare", lqr_note="the LQR cost itself (dense DARE)", notes=_lqr_notes(problem),
    )


def _lqr_notes(problem: SynthesisProblem) -> tuple[str, ...]:
    """What LQR leaves out of a problem that states it (it is centralized, undelayed u(t) = K x(t))."""
    rfd = () if problem.rfd is None else (f"LQR is centralized over every actuator: rfd = {problem.rfd:g} does not "
                                          f"apply to it (method 'sls' or 'mdesign' chooses actuators)",)
    if problem.sense_delay == 0:
        return rfd
    return rfd + (f"LQR is undelayed full-state feedback u(t) = K x(t): the sensing delay s = {problem.sense_delay} "
            f"does not apply to it (method 'sls' or 'mdesign' designs for it)",)

