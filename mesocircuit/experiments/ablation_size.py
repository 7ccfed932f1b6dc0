"""What ablating an implemented loop costs in memory (its dense spectral elements and frequency samples,
experiments/loop.py), checked before anything is synthesized or allocated, and the horizons the
frequency samples start at and may grow to."""

from __future__ import annotations

import numpy as np

__all__ = ["SPECTRA_BUDGET", "check_ablation_size", "spectra_bytes", "start_horizon"]

# the frequency samples of the loop are dense (about eight complex n x (n + m) arrays per point): the
# horizon is doubled only while they fit in this, and a loop whose first horizon does not is refused
SPECTRA_BUDGET = 3 * 2**30


def start_horizon(T: int) -> int:
    """The first number of frequency points for a loop of horizon T: a power of two, at least 4 (T + 1)
    and 64."""
    return int(max(64, 2 ** int(np.ceil(np.log2(4 * (T + 1))))))



def spectra_bytes(n: int, m: int, N: int) -> int:
    """Memory in bytes of the frequency samples of an n-state, m-input loop on N points (about eight complex n x (n + m) arrays per point)."""
    return 8 * 16 * (int(n) + int(m)) * int(n) * (int(N) // 2 + 1)


def _ablation_bytes(n: int, m: int, T: int) -> int:
    """Peak memory of an ablation at its first horizon: the dense spectral elements R, M and the plant
    (experiments/loop.py) plus the frequency samples."""
    n, m, T = int(n), int(m), int(T)
    dense = 8 * ((T + 2) * n * n + (T + 1) * m * n + n * n + n * m)
    return dense + spectra_bytes(n, m, start_horizon(T))


def check_ablation_size(n_states: int, n_inputs: int, horizon: int, limit: int | None = None) -> int:
    """Raise SizeError (exit 2) when ablating an n-state loop with horizon T cannot fit: its dense
    spectral elements and frequency samples grow as n^2 (the experiment is for networks of a few
    hundred states). `limit` defaults to the smaller of SPECTRA_BUDGET and the memory available now.
    Returns the estimate in bytes. Called before anything is synthesized or allocated."""
    from mesocircuit.realizations.size import available_memory, check_horizon
    from mesocircuit.core.errors import SizeError

    n, m, T = int(n_states), int(n_inputs), int(horizon)
    check_horizon(T)
    budget = min(SPECTRA_BUDGET, available_memory()) if limit is None else int(limit)
    need = _ablation_bytes(n, m, T)
    if need <= budget:
        return need
    # the largest network of the same shape (inputs per state) that fits: need grows as n^2
    ratio = m / max(n, 1)
    lo, hi = 1, max(n, 2)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if _ablation_bytes(mid, round(mid * ratio), T) <= budget else (lo, mid)
    raise SizeError(f"this loop is too large to ablate: n = {n:,} states, {m:,} inputs, T = {T} need "
                    f"~{need / 2**30:.1f} GiB of dense frequency samples ((T+2) n^2 spectral elements and "
                    f"{start_horizon(T) // 2 + 1} frequency points of n x (n+m) complex arrays), more than the "
                    f"{budget / 2**30:.1f} GiB budget; ablate a smaller instance of the same network (at most "
                    f"~{lo:,} states here) or a shorter horizon")
