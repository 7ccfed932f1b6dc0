"""Regularization for design of the sensors (output feedback, conventions section 9): the penalized stage adds
lambda * sum_q ||column q of N and of L, over every k||_2 (a group lasso, one group per sensor: what the controller
reads from sensor q is N(k)[:, q] and L(k)[:, q], so a zero group means sensor q is never read) to the H2 cost; the
sensors whose group survives (above KEEP_TOL of the largest, as rfd's all-k rule) are kept and the design is
re-solved with those only (C restricted to their rows). The penalized stage is one exact cvxpy/Clarabel solve of
the assembled output-feedback problem (outfb/qp.assemble: the same unknowns, constraints and H2 weights the
exact sparse path solves), refused above MAX_UNKNOWNS."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from mesocircuit.core.errors import InfeasibleError, InputError, SolverError
from mesocircuit.synthesis.outfb.design import design_output_feedback

__all__ = ["SensorRfdRecord", "synthesize_sensor_rfd", "KEEP_TOL", "MAX_UNKNOWNS"]

KEEP_TOL = 1e-4          # a sensor is kept when its group norm exceeds this fraction of the largest
MAX_UNKNOWNS = 40_000    # the penalized stage is one second-order cone program
VANISHED = 1e-6          # ... none when the largest is below this fraction of the unpenalized design's largest
_TOL = 1e-10


@dataclass(frozen=True, eq=False)
class SensorRfdRecord:
    """What sensor selection found: `group_norms[q]` = ||column q of N and L over every k|| at the penalized
    optimum (original sensor indices), `kept_sensors` (and the nodes they sit at), the penalized stage's H2 and
    penalty, and the re-solved design's H2."""

    lam: float
    group_norms: np.ndarray
    kept_sensors: np.ndarray
    kept_sensor_nodes: np.ndarray
    threshold: float
    unpenalized_h2: float
    penalized_h2: float
    penalty: float
    final_h2: float
    final_normalized: float | None
    seconds: float

    @property
    def objective(self) -> float:
        return self.penalized_h2 + self.lam * self.penalty

    def to_dict(self) -> dict:
        from mesocircuit.core.display import json_number as num

        return {"sensors_lambda": float(self.lam), "solver": "cvxpy-clarabel", "candidate_sensors": int(self.group_norms.size),
                "kept_sensors": [int(q) for q in self.kept_sensors],
                "kept_sensor_nodes": [int(v) for v in self.kept_sensor_nodes],
                "rule": "||column q of N and L over every k||_2 > 1e-4 * the largest",
                "threshold": num(self.threshold), "group_norms": [num(float(c)) for c in self.group_norms],
                "unpenalized_h2": num(self.unpenalized_h2), "penalized_h2": num(self.penalized_h2),
                "penalty": num(self.penalty), "objective": num(self.objective), "final_h2": num(self.final_h2),
                "final_normalized": num(self.final_normalized)}


def synthesize_sensor_rfd(plant, problem, meas, solver: str = "auto", reference=None, quiet: bool = True):
    """The penalized stage, the kept sensors and the design re-solved with them: the final OutputFeedbackMaps
    (its measurement holds the kept sensors only) carrying the SensorRfdRecord as `.rfd`."""
    start = time.perf_counter()
    lam = float(problem.rfd_sensors)
    plain = problem.replace(rfd_sensors=None)
    full = design_output_feedback(plant, plain, meas, solver=solver, reference=reference, quiet=quiet)
    norms, h2 = _penalized(plant, plain, meas, lam)
    threshold = KEEP_TOL * float(norms.max(initial=0.0))
    # every group at round-off of the unpenalized design's scale: the penalty zeroed them all (nothing is read)
    scale = float(_group_norms(full, meas).max(initial=0.0))
    alive = norms.max(initial=0.0) > VANISHED * scale
    kept = np.flatnonzero(norms > threshold) if threshold > 0 and alive else np.arange(0)
    if kept.size == 0:
        raise InputError(f"rfd_sensors = {lam:g} drops every sensor (no column group of N, L survives); use a smaller "
                         f"rfd_sensors")
    fewer = replace(meas, C=meas.C[kept], sensor_node=meas.sensor_node[kept])
    final = design_output_feedback(plant, plain, fewer, solver=solver, reference=reference, quiet=quiet)
    normalized = None if full.reference_cost is None or full.reference_cost <= 0 else final.h2_cost / full.reference_cost
    record = SensorRfdRecord(lam=lam, group_norms=norms, kept_sensors=kept,
                             kept_sensor_nodes=np.unique(meas.sensor_node[kept]), threshold=threshold,
                             unpenalized_h2=full.h2_cost, penalized_h2=h2, penalty=float(norms.sum()),
                             final_h2=final.h2_cost, final_normalized=normalized, seconds=time.perf_counter() - start)
    nodes = ", ".join(str(int(v)) for v in record.kept_sensor_nodes)
    note = (f"rfd_sensors: lambda = {lam:g} keeps {kept.size} of {meas.n_sensors} sensors, at nodes [{nodes}] "
            f"(cvxpy-clarabel group lasso over the columns of N and L); penalized-stage H2 {h2:.6g}, this design "
            f"re-solved with those only: H2 {final.h2_cost:.6g}")
    return replace(final, problem=plain.replace(rfd_sensors=lam), notes=final.notes + (note,), rfd=record,
                   reference_cost=full.reference_cost, reference_note=f"{full.reference_note}; with every candidate sensor",
                   solve_time=time.perf_counter() - start)


def _group_norms(maps, meas) -> np.ndarray:
    """||column q of N(k) and L(k), every k||_2 of solved maps, per sensor q."""
    total = np.zeros(meas.n_sensors)
    for family in (maps.N, maps.L):
        for element in family:
            total += np.asarray(element.multiply(element).sum(axis=0)).ravel()
    return np.sqrt(total)


def _penalized(plant, problem, meas, lam: float):
    """(group norms per sensor, H2) at the exact optimum of H2 + lam * sum_q ||z_q||, z_q the entries of column q
    of N(k) and L(k) over every k, subject to section 9's constraints (one Clarabel solve)."""
    import warnings

    import cvxpy as cp

    from mesocircuit.synthesis.outfb.qp import assemble, supports
    from mesocircuit.synthesis.weights import weight_matrices

    Q, Ru = weight_matrices(plant, problem)
    qp = assemble(plant, problem, meas, supports(plant, problem, meas), Q, Ru)
    if qp.n_vars > MAX_UNKNOWNS:
        raise InputError(f"rfd_sensors solves its penalized stage as one cvxpy/Clarabel problem; this one has "
                         f"{qp.n_vars:,} unknowns, above {MAX_UNKNOWNS:,}: lower the locality or the horizon, or use a "
                         f"smaller network")
    z = cp.Variable(qp.n_vars)
    reads = (qp.var_family == 1) | (qp.var_family == 3)     # N and L: what is read from each sensor
    groups = [np.flatnonzero(reads & (qp.var_col == q)) for q in range(meas.n_sensors)]
    penalty = sum(cp.norm(z[g], 2) for g in groups if g.size)
    H = (qp.H + qp.H.T) / 2
    prob = cp.Problem(cp.Minimize(cp.quad_form(z, cp.psd_wrap(H)) + lam * penalty), [qp.C @ z == qp.b])
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=_TOL, tol_gap_rel=_TOL, tol_feas=_TOL, max_iter=500)
        except cp.error.SolverError as exc:
            raise SolverError(f"Clarabel failed on the rfd_sensors group lasso: {exc}", status="solver_error") from None
    if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise InfeasibleError("no closed loop meets the constraints (rfd_sensors penalized stage)")
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or z.value is None:
        raise SolverError(f"the rfd_sensors group lasso was not solved (cvxpy status {prob.status})",
                          status=str(prob.status))
    zv = np.asarray(z.value)
    norms = np.array([float(np.linalg.norm(zv[g])) for g in groups])
    return norms, float(zv @ (H @ zv))
