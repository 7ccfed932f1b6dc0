"""RFD's solver "auto" (synthesis/rfd.py): when the reweighted solves of a localized problem hand the penalized stage
to the exact group lasso (cvxpy/Clarabel), the rule and the measurements it was derived from."""

from __future__ import annotations

import numpy as np

from mesocircuit.synthesis.hops import hops_within, locality_hops
from mesocircuit.synthesis.plant import Plant
from mesocircuit.synthesis.problem import SynthesisProblem

__all__ = ["auto_iteration_budget", "AUTO_LEAVING", "AUTO_CAP_SHARE", "AUTO_PROBE_ITERATIONS"]

# solver "auto" on a localized problem starts with the reweighted solves and hands the penalized stage to the exact
# group lasso (one cvxpy/Clarabel solve) when they show they will be slow. Measured (benchmarks/rfd_scale.py,
# results/rfd_scale.txt; jittered rings, T = 20): where no actuator leaves they converge in 24 to 50 iterations, at
# most 0.43 of what the exact solve costs (42 iterations at 100 nodes, d = 2, where the ratio below is 97); where
# actuators leave (d = 3, lambda = 300) they leave one at a time, each change of the active set (a new setup) and
# the slow decay of the rows heading for zero costing iterations: 52 iterations at 20 nodes (3 setups), 119 at 100
# (10), 184 at 300 (18), 244 at 1000 (41 setups, 64 to 92 s against 26.5 to 31 s exact). So the exact solve takes
# over
# - when a row that shrank rfd.SHRINK_STEPS iterations running is below AUTO_LEAVING of the largest (an actuator
#   leaving: the rows the optimum keeps stayed above 4.7e-2 of the largest on the d = 2 rings; at d = 3, lambda
#   = 300 the first row passes 1e-2 after 10 to 14 iterations: auto then costs 0.70 to 1.19 times cvxpy over two
#   runs of the benchmark; 2e-2, or two shrinking iterations, would save one iteration), or
# - after AUTO_CAP_SHARE of the exact solve's expected cost in iterations (a safety net none of the benchmarks
#   reaches; a localized problem that reached it would cost about 1.6 times cvxpy).
AUTO_LEAVING = 1e-2
AUTO_CAP_SHARE = 0.6
# The exact solve's cost over one reweighted iteration's, by U = T sum_j (s_j + a_j) (an upper bound on the map
# entries: s_j states, a_j actuators within the largest radius of column j). Whole cvxpy rfd syntheses over the
# first 12 reweighted iterations' mean, jittered rings, T = 20, measured one after another on this 2-core machine:
#   ring, d      20,2  20,3  100,2  100,3  300,2  300,3  1000,2   1000,3
#   U (1000s)     4     5.6   20     28     60     84     200      280
#   cvxpy (s)    0.37  0.26  1.11   1.72   3.31   7.50   25.7     53.1
#   ratio        74    49    97     80     152    162    246      231
# fitted (least squares in log-log, within 35 % of each): ratio = AUTO_COST_RATIO * (U / 1e5) ** AUTO_COST_EXPONENT.
# A ratio of seconds on one machine: the budget in iterations it gives is the same on any machine.
AUTO_COST_RATIO, AUTO_COST_EXPONENT = 168.0, 0.35
AUTO_PROBE_ITERATIONS = 6   # ... and at least this many iterations (symmetric plants converge in 3 to 5)


def auto_iteration_budget(plant: Plant, problem: SynthesisProblem) -> int | None:
    """How many reweighted iterations solver "auto" allows at most before the exact group lasso takes over: None
    without locality (the reweighted solves always run: one shared factorization per iteration, 40 iterations in
    0.3 s on a 20-node ring at lambda = 20 against 3.5 s for cvxpy), else AUTO_CAP_SHARE of the exact solve's
    modelled cost in iterations, at least AUTO_PROBE_ITERATIONS (the model and its measurements: the constants
    above). The reweighted solves also stop early when an actuator starts leaving (AUTO_LEAVING).

    Parameters
    ----------
    plant : Plant
        The plant with every candidate actuator.
    problem : SynthesisProblem
        The unpenalized problem (its supports set the local problems' sizes).

    Returns
    -------
    int or None
        The most reweighted iterations before the exact solve takes over; None: no limit (no locality).

    Examples
    --------
    >>> from mesocircuit.synthesis import SynthesisProblem, ring
    >>> auto_iteration_budget(ring(20, actuated="all"), SynthesisProblem(horizon=20)) is None
    True
    >>> auto_iteration_budget(ring(1000, actuated="all"), SynthesisProblem(horizon=20, locality=2, comm_speed=1))
    128
    """
    rmax = float(problem.radius(np.arange(problem.T + 1)).max())
    if not np.isfinite(rmax):
        return None
    near = hops_within(locality_hops(plant, problem.directed, rmax + 1), rmax).astype(bool).astype(float)
    states = near @ np.bincount(plant.state_node, minlength=plant.n_nodes).astype(float)
    acts = near @ np.bincount(plant.actuator_node, minlength=plant.n_nodes).astype(float)
    unknowns = problem.T * float(np.sum(states[plant.state_node] + acts[plant.state_node]))
    ratio = AUTO_COST_RATIO * (unknowns / 1e5) ** AUTO_COST_EXPONENT
    return int(max(AUTO_PROBE_ITERATIONS, AUTO_CAP_SHARE * ratio))
