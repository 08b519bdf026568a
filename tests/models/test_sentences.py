"""models.sentences' streaming row conversion: _typed_row gives what _typed gives column by column."""

from __future__ import annotations

import numpy as np
import pytest

from pairvo.models.sentences import _PAIR_STORAGE, _typed, _typed_row


def _value(name: str, storage, rng: np.random.Generator, case: int):
    dtype, floating = storage
    if case == 0 or (case == 1 and rng.random() < 0.5):
        return None  # a null of any type (a pair without a pose, a missing column)
    if floating:
        return float(rng.normal() * 10.0 ** rng.integers(-8, 8))
    if np.dtype(dtype).kind in "iub":
        return bool(rng.integers(2)) if np.dtype(dtype).kind == "b" else int(rng.integers(-300, 300))
    return f"{name}-{case}"


@pytest.mark.parametrize("case", [0, 1, 2])
def test_a_row_converts_as_column_by_column(case):
    rng = np.random.default_rng(case)
    row = {name: _value(name, storage, rng, case) for name, storage in _PAIR_STORAGE.items()}
    row.pop(next(iter(row)))  # a column the row lacks reads as null
    got = _typed_row(row)
    assert list(got) == list(_PAIR_STORAGE)
    for name, storage in _PAIR_STORAGE.items():
        want = _typed([row.get(name)], storage)
        assert got[name].dtype == want.dtype and got[name].shape == want.shape == (1,), name
        if want.dtype.kind == "f":
            np.testing.assert_array_equal(got[name], want)  # NaN equals NaN here
        else:
            assert got[name].tolist() == want.tolist(), name
