"""Small rendered sequences shared by the renderer tests (rendered once per test session)."""
from __future__ import annotations

import pytest

from pipelines.synth import load_preset
from pipelines.synthesize import synthesize

FRAMES = 8


def day_conf(**traj):
    # dense traffic so that 8 frames surely show moving objects
    return load_preset("open_road", overrides={"trajectory": {"source": "procedural", **traj},
                                               "scene": {"cars_oncoming_per_km": 60.0, "cars_same_per_km": 40.0}})


@pytest.fixture(scope="session")
def day_sequence(tmp_path_factory):
    """An 8-frame open-road day sequence with traffic, and the same one without moving objects."""
    root = tmp_path_factory.mktemp("synth")
    conf = day_conf()
    with_objs = synthesize(conf, root / "with", "train", 1, FRAMES, seed=3, progress=False) / "00"
    without = synthesize(conf, root / "without", "train", 1, FRAMES, seed=3, moving=False, progress=False) / "00"
    return with_objs, without
