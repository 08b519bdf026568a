"""core.stats.median against np.median: the same value, bit for bit, and the same dtype."""

from __future__ import annotations

import numpy as np
import pytest

from pairvo.core.stats import median


@pytest.mark.parametrize("n", [1, 2, 3, 8, 51, 500])
@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int64, np.uint8])
def test_median_is_numpys(n, dtype):
    rng = np.random.default_rng(n)
    values = (
        (rng.normal(size=n) * 40).astype(dtype)
        if dtype in (np.float64, np.float32)
        else rng.integers(0, 200, n).astype(dtype)
    )
    for v in (values, np.round(values / 7) * 7, values.reshape(-1, 1) if n > 1 else values):  # ties, 2-D
        got, want = median(v), np.median(v)
        assert got == want and np.asarray(got).dtype == np.asarray(want).dtype


def test_median_of_a_list_and_nan_and_nothing():
    assert median([3.0, 1.0, 2.0, 10.0]) == np.median([3.0, 1.0, 2.0, 10.0]) == 2.5
    assert np.isnan(median([1.0, np.nan, 2.0]))
    assert np.isnan(median(np.zeros(0)))
