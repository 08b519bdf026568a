"""Shared fixtures: the real data in ../shared/data (skipped when absent, a failure under CI)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        if os.environ.get("CI") == "true":
            pytest.fail(f"{SHARED_DATA} is absent, and CI=true requires the real data")
        pytest.skip(f"{SHARED_DATA} is absent (the real KITTI clip and trajectories live there)")
    return SHARED_DATA
