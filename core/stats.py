"""Order statistics of the small arrays one pair produces, at a fraction of numpy's per-call cost."""

from __future__ import annotations

import numpy as np


def median(values) -> np.floating:
    """np.median of ``values`` (any shape, flattened; a list or an array), the same value bit for
    bit: the middle of the sorted values, or the mean of the two middle ones in the values' float
    type (integers as float64); NaN when any value is NaN or there are none. np.median's own
    checks and dispatch cost about 30 µs a call, several times the sort of a few hundred values,
    and the streaming feature stage takes some twenty medians per pair."""
    a = np.asarray(values)
    if a.dtype.kind != "f":
        a = a.astype(np.float64)
    s = np.sort(a, axis=None)  # NaNs sort last
    n = s.size
    if n == 0 or np.isnan(s[-1]):
        return a.dtype.type(np.nan)
    k = n // 2
    return s[k] if n % 2 else (s[k - 1] + s[k]) / 2
