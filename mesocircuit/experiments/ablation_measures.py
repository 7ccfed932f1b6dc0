"""The numbers of an ablation (ablation.py): the spectral radius of each ablated loop (the dense block
companion where it is small, else the zeros of the low-rank factor or ARPACK) and the H2 cost of each
stable one, the horizon doubled until it converges (experiments/loop.py computes both on the frequency
samples)."""

from __future__ import annotations

import numpy as np

from mesocircuit.experiments.ablation_size import SPECTRA_BUDGET, spectra_bytes
from mesocircuit.experiments.loop import (COMPANION_LIMIT, ImplementedLoop, RemovalSet, companion_radius,
                                          sparse_companion_radius, zeros_radius)

__all__ = ["removal_radii", "removal_costs", "CONVERGENCE_TOL", "WIDE_REMOVAL"]

# the H2 sums are doubled in length until the result on N points agrees with that on N/2 to this
CONVERGENCE_TOL = 1e-10
# removals reading more source states than this get their poles from ARPACK, not the low-rank zeros
WIDE_REMOVAL = 16


def removal_radii(loop: ImplementedLoop, removals: list[RemovalSet], s_coeff: list, health) -> tuple[np.ndarray, str, float]:
    """(spectral radius of each ablated implementation, how they were computed, the intact one's: the
    health pass's `health`); `s_coeff`: the low-rank factors of the removals (loop.removal_h2)."""
    n, T = loop.n, loop.T
    # the intact loop's radius is the health pass's, as compile reports it (one health path)
    rho0, how = float(health.spectral_radius), f"the health pass: {health.note}"
    if n * T <= COMPANION_LIMIT:
        stacks = []
        for rem in removals:
            R, M = loop.removed(rem)
            stacks.append(loop.defects(R, M))
        rho = np.concatenate([companion_radius(np.stack(stacks[i:i + 64])) for i in range(0, len(stacks), 64)]) \
            if stacks else np.zeros(0)
        return rho, "eigenvalues of the ablated loop's block companion (dimension n T, dense, exact)", float(rho0)
    # the new poles of a removal are the zeros of det S(z), from the frequency samples of S; a removal
    # reading many source states (a whole class) goes to ARPACK on its own sparse companion instead
    rho = np.empty(len(removals))
    for i, (rem, s) in enumerate(zip(removals, s_coeff)):
        if s is None:
            rho[i] = rho0
        else:
            zr = None if rem.sources.size > WIDE_REMOVAL else zeros_radius(s)
            if zr is None:
                R, M = loop.removed(rem)
                rho[i] = sparse_companion_radius(loop.D(R, M))
            else:
                rho[i] = max(rho0, zr)
    return rho, (f"intact poles from {how}; the new poles of each removal are the zeros of det(I + G_J C)(z), "
                 f"the low-rank factor of the ablated loop (removals reading more than {WIDE_REMOVAL} states: "
                 f"ARPACK on the ablated loop's sparse block companion, as for those whose det S decays slowly)"), float(rho0)


def removal_costs(loop: ImplementedLoop, removals, stable: np.ndarray, max_horizon: int, spec, first):
    """(H2, horizon, converged) of every `stable` ablation, and the intact loop's H2 and horizon, the
    horizon doubled until converged (at most `max_horizon`); `first` holds the results on `spec`'s grid for every removal."""
    count = len(removals)
    h2 = np.full(count, np.nan)
    horizon = np.zeros(count, dtype=np.int64)
    converged = np.zeros(count, dtype=bool)
    N = spec.N
    todo = np.flatnonzero(stable)
    fine, coarse = first[0][todo], first[1][todo]
    intact, intact_N = None, None
    while True:
        if intact is None:
            i_fine, i_coarse = loop.intact_h2(spec), loop.intact_h2(spec, every=2)
            if abs(i_fine - i_coarse) <= CONVERGENCE_TOL * abs(i_fine) or N >= max_horizon:
                intact, intact_N = i_fine, N
        if todo.size:
            ok = np.abs(fine - coarse) <= CONVERGENCE_TOL * np.abs(fine)
            h2[todo], horizon[todo], converged[todo] = fine, N, ok
            todo = todo[~ok]
        if (intact is not None and todo.size == 0) or N >= max_horizon or not _affordable(loop, 2 * N):
            if intact is None:
                intact, intact_N = loop.intact_h2(spec), N
            return h2, horizon, converged, intact, intact_N
        N *= 2
        spec = loop.spectra(N)
        fine, coarse, _ = loop.removal_h2(spec, [removals[i] for i in todo]) if todo.size else (None, None, None)


def _affordable(loop: ImplementedLoop, N: int) -> bool:
    """The frequency samples on N points fit in SPECTRA_BUDGET."""
    return spectra_bytes(loop.n, loop.m, N) <= SPECTRA_BUDGET
