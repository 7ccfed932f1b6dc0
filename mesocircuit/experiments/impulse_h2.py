"""The implemented H2 cost of a compiled controller with its plant (what `compare` and `ablate` report):
the weighted impulse responses of the realization's own equations (its impulse_sources) summed over an
infinite horizon until they decay (compare.py's docstring says how), inf where the loop is unstable;
realizations holding the same loop (patch, wires, broadcast) share one run (loop_key)."""

from __future__ import annotations

import math

__all__ = ["implemented_h2_of", "implemented_h2_run", "loop_key", "canonical_gains", "H2_TAIL", "H2_MAX_EXTRA_STEPS"]

# the implemented H2 runs until the tail of the impulse responses is below this fraction of the sum
H2_TAIL = 1e-9
# and at most this many steps past the horizon (a loop that decays slower is reported with a note)
H2_MAX_EXTRA_STEPS = 4000


def implemented_h2_of(compiled, health=None) -> float | None:
    """H2 of plant + compiled graph over an infinite horizon (what `ablate` calls the intact cost), for any
    realization of an SLS design; None when the implemented loop is not internally stable or undecided
    (`health`, when given, says so first). A realization whose loop closes through psi (psi_form) is summed
    by experiments/loop.implemented_h2; the others (the plant model, output feedback) from their decaying
    impulse responses (the realization's impulse_sources), as compare sums them."""
    if health is not None and health.stable is False:
        return None
    from mesocircuit.realizations import realization_of_graph

    if realization_of_graph(compiled.graph, "the implemented H2").psi_form:
        from mesocircuit.experiments.loop import implemented_h2

        return implemented_h2(compiled.graph, compiled.maps)
    from mesocircuit.analysis.health import numerical_health

    health = numerical_health(compiled.graph, compiled.maps) if health is None else health
    h2, _ = implemented_h2_run(compiled, health, {}, loop_key(compiled.graph))
    return h2 if math.isfinite(h2) else None


def canonical_gains(graph):
    """(the realization `graph` records, its gains read back from the graph) in one order (matrix, k,
    row, col) whatever order its blocks were built in."""
    import numpy as np

    from mesocircuit.realizations import realization_of_graph

    real = realization_of_graph(graph, "compare")
    g = real.read_gains(graph)
    return real, g.subset(np.lexsort((g.col, g.row, g.k, g.matrix)))


def loop_key(graph) -> tuple:
    """What the implemented loop of `graph` depends on, as a hashable key: the realization's loop rules
    (response, health) and its gains; equal keys, equal loops."""
    real, g = canonical_gains(graph)
    return (type(real).response, type(real).health, g.matrix.tobytes(), g.k.tobytes(), g.row.tobytes(),
            g.col.tobytes(), g.value.tobytes())


def implemented_h2_run(compiled, health, runs: dict, key: tuple) -> tuple[float, str | None]:
    """(implemented H2, note): the weighted impulse responses of the implemented loop summed until they
    decay; inf where the loop is unstable, NaN where stability is undecided. `runs` caches by `key`
    (loop_key): realizations with the same loop share one run."""
    from mesocircuit.synthesis.weights import weight_matrices

    early = _h2_undecided(health)
    if early is not None:
        return early
    graph, maps = compiled.graph, compiled.maps
    real, gains = canonical_gains(graph)
    if key in runs:
        return runs[key]
    plant = maps.plant
    Q, Ru = weight_matrices(plant, maps.problem)
    T = maps.horizon
    steps = _h2_steps(health, T)
    runs[key] = _summed_h2(real.impulse_sources(maps, gains, T, steps), Q, Ru, T, steps, health)
    return runs[key]


def _h2_undecided(health):
    """(inf, None) for an unstable loop, (NaN, note) where its radius is unknown or >= 1, else None."""
    if health.stable is False:
        return math.inf, None
    rho = health.spectral_radius
    if rho is None or not math.isfinite(rho) or rho >= 1:
        return math.nan, "stability undecided: implemented H2 not computed"
    return None


def _h2_steps(health, T: int) -> int:
    """Steps to sum: past T until rho^(2k) is below H2_TAIL (at most H2_MAX_EXTRA_STEPS more)."""
    rho = float(health.spectral_radius)
    extra = H2_MAX_EXTRA_STEPS if rho >= 1 else min(H2_MAX_EXTRA_STEPS,
                                                     int(math.ceil(math.log(H2_TAIL) / (2 * math.log(max(rho, 1e-3)))))
                                                     + 5)
    return T + extra


def _summed_h2(sources, Q, Ru, T: int, steps: int, health) -> tuple[float, str | None]:
    """(sum over `sources` (weight, response generator) of weight * sum_k x'Qx + u'R_u u, note)."""
    undecided = None
    if health.stable is None:   # the bracket contains 1: sum the responses anyway, and say so
        undecided = (f"stability undecided (radius in [{health.bounds[0]:.4f}, {health.bounds[1]:.4f}]); implemented "
                     f"H2 summed from the responses as if the radius were {float(health.spectral_radius):.4f}")
    total, tail = 0.0, 0.0
    last = max(steps - 5, T + 1)
    for weight, responses in sources:
        for _, _, X, U in responses:
            for k in range(steps + 1):
                part = weight * (_weighted(X[k], Q) + _weighted(U[k], Ru))
                total += part
                if k >= last:
                    tail += part
    note = None
    if total > 0 and tail > 1e-6 * total:
        note = (f"the impulse responses had not decayed after {steps} steps (last 5 steps hold {tail / total:.1e} "
                f"of the sum): implemented H2 is a lower bound")
    if undecided:
        note = undecided if note is None else f"{undecided}; {note}"
    return float(total), note


def _weighted(rows, W) -> float:
    """sum over impulses of v^T W v for the rows v of `rows` (CSR, one row per impulse)."""
    if rows.nnz == 0:
        return 0.0
    return float((rows @ W).multiply(rows).sum())
