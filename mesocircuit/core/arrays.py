"""Array helpers where NumPy's general routine is slow at this project's sizes.

`unique`: the sorted distinct values of an integer (or bool) array. NumPy 2.3+ answers a plain
`np.unique` on integers through a hash table that is up to ~90x slower than sorting on 10^7
entries spread over a wide range (13.3 s against 0.15 s here); the passes call it on arrays of
every edge or gain of a 10^5-node controller. Other dtypes (floats: NaN handling) go to np.unique.
"""

from __future__ import annotations

import numpy as np

__all__ = ["unique", "concat_ranges"]


def unique(values) -> np.ndarray:
    """np.unique(values) (sorted distinct values, flattened), by sorting for integer/bool input."""
    a = np.asarray(values)
    if a.dtype.kind not in "iub":
        return np.unique(a)
    s = np.sort(a, axis=None)
    if s.size < 2:
        return s
    keep = np.empty(s.size, dtype=bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]


def concat_ranges(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Concatenation of arange(s, e) for each pair, without a Python loop (CSR row gathers)."""
    lengths = ends - starts
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.repeat(starts - np.r_[0, np.cumsum(lengths)[:-1]], lengths)
    return np.arange(total) + offsets
