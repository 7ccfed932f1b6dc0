"""mesocircuit.core.arrays: the sort-based helpers give exactly NumPy's answers."""

from __future__ import annotations

import numpy as np
import pytest

from mesocircuit.core.arrays import concat_ranges, unique


@pytest.mark.parametrize("values", [
    np.array([5, 3, 3, -2, 9, 5, 0], dtype=np.int64),
    np.random.default_rng(0).integers(0, 10**12, 5000),
    np.array([[4, 1], [1, 7]], dtype=np.int32),            # flattened, as np.unique does
    np.array([True, False, True]),
    np.array([], dtype=np.int64),
    np.array([7], dtype=np.int16),
    np.array([2.5, np.nan, 1.0, np.nan, 2.5]),             # floats go to np.unique (NaNs collapse)
], ids=["small", "wide", "2-d", "bool", "empty", "one", "float"])
def test_unique_equals_numpy(values):
    got, want = unique(values), np.unique(values)
    assert got.dtype == want.dtype
    assert np.array_equal(got, want, equal_nan=want.dtype.kind == "f")


def test_concat_ranges_is_the_concatenation_of_aranges():
    starts, ends = np.array([3, 0, 7, 7]), np.array([6, 2, 7, 9])
    assert np.array_equal(concat_ranges(starts, ends), np.r_[3:6, 0:2, 7:9])
    assert concat_ranges(np.array([4]), np.array([4])).size == 0
