"""The size guard of output-feedback synthesis (conventions section 9), checked before any support, QP or hop
list of the problem is built: its unknowns (the support entries of R, N, M, L, counted from the node
neighbourhoods and the states, actuators and sensors per node), their coupling (unknowns per column), the
memory synthesis, compile and analysis need and, where the exact sparse factorization is the path (a
coupling beyond what the local ADMM takes: no locality, or a large one), that factorization's work. A
problem beyond the memory available (`mesocircuit.core.memory.available_memory`: the machine, RLIMIT_AS, the
cgroup) or beyond OUTFB_MAX_WORK is refused with the estimate and what to change (SizeError, exit 2).

The constants are measured on this project's 2-core test machine (under load):
- ring(2000) and ring(8000) with d = 2, c = 1, T = 20 (0.625 M and 2.5 M unknowns, ADMM): 0.62 and 2.22 GB
  peak for the whole compile, i.e. ~850 bytes per unknown;
- ring(20), ring(30), ring(40) without locality (24 k, 54 k, 96 k unknowns, 600 to 1200 per column, exact
  path): 0.54, 1.83, 3.96 GB peak (~40 bytes per unknown per coupled unknown) in 12, 59 and 161 s, i.e.
  about 1.2 to 1.5 s per 1e9 of unknowns x (unknowns per column)^2; ring(50) ran past 300 s at 7 GB,
  ring(100) aborted on a 33 GB allocation inside the solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesocircuit.core.errors import SizeError
from mesocircuit.synthesis.hops import node_hops
from mesocircuit.synthesis.problem import support_radius

__all__ = ["OutfbEstimate", "estimate_output_feedback", "check_output_feedback_size", "OUTFB_MAX_WORK",
           "OUTFB_BYTES_PER_UNKNOWN", "OUTFB_FILL_BYTES"]

OUTFB_BYTES_PER_UNKNOWN = 850
OUTFB_FILL_BYTES = 40
# the exact path's work cap, in unknowns x (unknowns per column)^2: about two minutes on the machine above
# (ring(40) without locality, 1.4e11, took 161 s; ring(30), 4.4e10, 59 s)
OUTFB_MAX_WORK = 1e11


@dataclass(frozen=True)
class OutfbEstimate:
    """`unknowns`: support entries of R, N, M, L (an upper bound: a sensing delay removes some of M and L);
    `per_column`: unknowns per column of [R; M] and [N; L]; `exact`: the exact sparse factorization is the
    path; `work`: its cost in unknowns x per_column^2 (0 on the ADMM path); `bytes`: peak memory of
    synthesis, compile and analysis."""

    unknowns: int
    per_column: float
    exact: bool
    work: float
    bytes: int

    def describe(self) -> str:
        path = (f"the exact sparse factorization, ~{self.work:.2g} unknowns x (unknowns per column)^2"
                if self.exact else "the local ADMM")
        return (f"~{self.unknowns:,} unknowns (~{self.per_column:,.0f} per column), solved by {path}, "
                f"~{self.bytes / 2**30:.2f} GiB to synthesize, compile and analyse")


def _hop_weights(plant, meas, rmax: float):
    """Per family R, N, M, L: the weight (row count x column count per node pair) summed by hop 0..H, as a
    cumulative array, and H (the largest hop counted; None: every pair, the radius spans the network)."""
    nodes = plant.n_nodes
    ns = np.bincount(plant.state_node, minlength=nodes).astype(float)
    na = np.bincount(plant.actuator_node, minlength=nodes).astype(float)
    nq = np.bincount(meas.sensor_node, minlength=nodes).astype(float)
    per_pair = {"R": (ns, ns), "N": (ns, nq), "M": (na, ns), "L": (na, nq)}
    if not math.isfinite(rmax):   # instantaneous and unbounded: every pair of a (connected) network, and hop 0
        same = {f: float(np.dot(r, c)) for f, (r, c) in per_pair.items()}
        every = {f: float(r.sum() * c.sum()) for f, (r, c) in per_pair.items()}
        return same, every
    rmax = min(rmax, float(nodes))
    table = node_hops(plant, rmax).tocoo()
    hops = table.data.astype(np.int64) - 1
    cum = {}
    for f, (r, c) in per_pair.items():
        hist = np.bincount(hops, weights=r[table.row] * c[table.col], minlength=int(rmax) + 1)
        cum[f] = np.cumsum(hist)
    return cum, None


def estimate_output_feedback(plant, problem, meas, solver: str = "auto") -> OutfbEstimate:
    """The size of section 9's problem for (plant, problem, meas) from the supports' rule alone (nothing of
    the problem's size is built; the hop table up to the largest radius is, as the state-feedback guard
    builds it)."""
    from mesocircuit.synthesis.outfb.dispatch import ADMM_MAX_LOCAL, ADMM_MIN_VARS

    T, d, c, a = problem.T, problem.locality, problem.comm_speed, problem.act_delay
    ks = np.arange(T + 1)
    radius = {f: support_radius(ks, d, c, a) for f in ("R", "N", "M")}
    radius["L"] = support_radius(ks + 1, None if d is None else d + 1, c, a)
    for f in ("R", "N", "M"):
        radius[f][0] = -1.0
    rmax = float(max(r.max() for r in radius.values()))
    cum, every = _hop_weights(plant, meas, rmax)
    unknowns = 0.0
    for f, r in radius.items():
        if every is not None:   # cum holds the hop-0 weights
            unknowns += sum(every[f] if rk > 0 else cum[f] for rk in r if rk >= 0)
        else:
            idx = np.minimum(r[r >= 0], cum[f].size - 1).astype(np.int64)
            unknowns += float(cum[f][idx].sum())
    unknowns = int(unknowns)
    per_column = unknowns / max(1, plant.n_states + meas.n_sensors)
    exact = solver in ("sparse", "kkt") or (solver == "auto" and (per_column > ADMM_MAX_LOCAL
                                                                   or unknowns < ADMM_MIN_VARS))
    work = float(unknowns) * per_column ** 2 if exact else 0.0
    need = OUTFB_BYTES_PER_UNKNOWN * float(unknowns) + (OUTFB_FILL_BYTES * float(unknowns) * per_column
                                                        if exact else 0.0)
    return OutfbEstimate(unknowns=unknowns, per_column=per_column, exact=exact, work=work, bytes=int(need))


def _hints(problem) -> str:
    first = ("set a locality bound (e.g. --locality 2: the coupling then stays local)" if problem.locality is None
             else f"lower the locality (now d = {problem.locality})")
    return f"{first}, use fewer nodes, or shorten the horizon (now T = {problem.T})"


def check_output_feedback_size(plant, problem, meas, solver: str = "auto", limit: int | None = None
                               ) -> OutfbEstimate:
    """SizeError (exit 2) when output-feedback synthesis of this problem would take more than
    OUTFB_MAX_WORK on the exact path, or more memory than `limit` bytes (default: available_memory())."""
    from mesocircuit.core.memory import available_memory

    est = estimate_output_feedback(plant, problem, meas, solver)
    if est.exact and est.work > OUTFB_MAX_WORK:
        minutes = est.work / OUTFB_MAX_WORK * 2
        raise SizeError(f"output-feedback synthesis of this problem is too large: {est.describe()}; that is beyond "
                        f"the cap of {OUTFB_MAX_WORK:.0e} (about two minutes on a 2-core machine; this one is "
                        f"estimated at ~{minutes:,.0f} minutes); {_hints(problem)}")
    limit = available_memory() if limit is None else int(limit)
    if est.bytes > limit:
        raise SizeError(f"output-feedback synthesis of this problem is too large for the memory available: "
                        f"{est.describe()}, but only {limit / 2**30:.2f} GiB is available; {_hints(problem)}")
    return est
