"""Logging levels for the libraries models/ trains with (no torch import: the CLIs call this at start-up)."""

from __future__ import annotations

import logging


def quiet_third_party() -> None:
    """Lightning's start-up notes (GPU available, tips) are noise for pairvo's users; keep its
    warnings. Lightning resets its level when imported, so callers repeat this after importing it."""
    verbose = logging.getLogger("pairvo").getEffectiveLevel() <= logging.DEBUG
    for name in ("lightning", "lightning.pytorch", "lightning.fabric", "numexpr"):
        logging.getLogger(name).setLevel(logging.DEBUG if verbose else logging.WARNING)
