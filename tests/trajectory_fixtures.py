"""TUM trajectory rows the bad-input tests write: a camera moving forward and sideways, turning slowly."""

from __future__ import annotations

import numpy as np


def tum_rows(n: int = 40, t0: float = 1305031102.0) -> list[str]:
    rows = []
    for i in range(n):
        a = 0.02 * i
        rows.append(
            f"{t0 + 0.1 * i:.4f} {0.3 * i:.6f} {0.01 * i * i:.6f} {0.05 * np.sin(i):.6f} "
            f"0 {np.sin(a / 2):.9f} 0 {np.cos(a / 2):.9f}"
        )
    return rows
