"""The tiny rendered park set (tests/conftest.py's ``tiny_features``) as baseline sequences."""

from __future__ import annotations

import pytest

from pairvo.pipelines.baselines import load_baseline_sequences


@pytest.fixture(scope="session")
def tiny_splits(tiny_features):
    """{"train": [...], "val": [...], "test": [...]} of :class:`BaselineSequence` (one each)."""
    return {split: load_baseline_sequences(tiny_features, ["park"], split) for split in ("train", "val", "test")}
