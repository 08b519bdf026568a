"""Fixtures of the features tests."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture
def tiny_preset(tmp_path: Path) -> Path:
    """SIFT preset with small chunks (2 pairs) so that short sequences have several parts."""
    p = tmp_path / "tiny.yaml"
    p.write_text("name: tiny\ndetect: {detector: sift, n_features: 500}\njob: {chunk_frames: 2}\n")
    return p
