"""Shared fixtures: the real data in ../shared/data (skipped when absent, a failure under CI), and
the ``slow`` tier: the tests that render, train, build a wheel, run the notebook or start a
browser. ``make test`` runs every test (CI); ``make test-fast`` leaves the slow ones out.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from infer_helpers import save_untrained, write_frames
from slow_tier import SLOW_FIXTURES, SLOW_MODULES

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TESTS = Path(__file__).resolve().parent


def pytest_collection_modifyitems(config, items):
    for item in items:
        module = Path(str(item.fspath)).resolve().relative_to(TESTS).as_posix()
        if module in SLOW_MODULES or SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        if os.environ.get("CI") == "true":
            pytest.fail(f"{SHARED_DATA} is absent, and CI=true requires the real data")
        pytest.skip(f"{SHARED_DATA} is absent (the real KITTI clip and trajectories live there)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def tiny_features(tmp_path_factory) -> Path:
    """A feature dataset of rendered park sequences (train, val, test; 14 frames each), made once."""
    from pairvo.features.preset import load_feature_preset
    from pairvo.pipelines.extraction.extract import extract_features
    from pairvo.pipelines.extraction.sources import Source
    from pairvo.pipelines.synthesize import synthesize

    root = tmp_path_factory.mktemp("tiny")
    sources = []
    for split in ("train", "val", "test"):
        folder = synthesize("park", root / "synth", split=split, sequences=1, frames=14, seed=3, progress=False)
        sources.append(Source(f"synthetic:{folder}", "park", split))
    conf, chunk = load_feature_preset("sift")
    return extract_features(conf, sources, root / "features", chunk_frames=chunk, progress=False)


@pytest.fixture(scope="module")
def orb_run(tmp_path_factory) -> Path:
    """An untrained ORB model's run folder (vo-infer and the install test run it)."""
    return save_untrained(tmp_path_factory.mktemp("run") / "orb-run")


@pytest.fixture(scope="module")
def frames(tmp_path_factory) -> Path:
    """A small folder of textured frames with camera motion (infer_helpers.write_frames)."""
    return write_frames(tmp_path_factory.mktemp("frames") / "images")
