"""The implemented loop's spectral radius as the executor shows it: the growth per step of graph +
plant run from a random impulse (renormalized every step), over the second half of the run. Health
tests compare the health pass's exact radius with it."""

import numpy as np


def executed_growth(graph, steps: int = 1500) -> float:
    from mesocircuit.graph.execute import lower, run_steps

    low = lower(graph)
    w0 = np.random.default_rng(0).normal(size=graph.n_states)
    logs, total = [], 0.0
    for _, _, r in run_steps(low, lambda t: w0 if t == 0 else 0.0, steps):
        size = np.linalg.norm(r[:low.n_z])
        total += np.log(size)
        r[:low.n_z] /= size
        logs.append(total)
    half = steps // 2
    return float(np.exp((logs[-1] - logs[half - 1]) / (steps - half)))
