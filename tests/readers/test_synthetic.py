"""SyntheticReader: a rendered sequence read as KITTI, plus what its scene.json knows (the camera height)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_kitti import make_sequence

from core.errors import InputError
from pipelines.readers import KittiReader, ResizedReader, SequenceReader, SyntheticReader, open_sequence


def _with_scene(seq: Path, scene: dict | str | None) -> Path:
    if scene is not None:
        (seq / "scene.json").write_text(scene if isinstance(scene, str) else json.dumps(scene))
    return seq


def test_drawn_mount_height_is_returned_and_passed_through_resizing(tmp_path):
    seq = _with_scene(
        make_sequence(tmp_path / "00"),
        {
            "camera": {"height_m": 1.83, "fps": 10.0},
            "camera_mount": {"height_m": 1.83, "pitch_deg": -1.2, "roll_deg": 0.4},
        },
    )
    r = open_sequence(f"synthetic:{seq}")
    assert isinstance(r, SyntheticReader) and isinstance(r, KittiReader) and r.kind == "synthetic"
    assert r.camera_height == pytest.approx(1.83)
    assert r.scene["camera_mount"]["pitch_deg"] == pytest.approx(-1.2)
    assert ResizedReader(r, 0.5).camera_height == pytest.approx(1.83)
    assert len(r) == 5 and r.read_image(0).shape == (10, 20)


def test_sequences_rendered_before_mounts_give_their_fixed_height(tmp_path):
    seq = _with_scene(make_sequence(tmp_path / "00"), {"camera": {"height_m": 1.65, "fps": 10.0}})
    assert open_sequence(f"synthetic:{seq}").camera_height == pytest.approx(1.65)


@pytest.mark.parametrize("scene", [None, {"camera": {"fps": 10.0}}, {}])
def test_no_known_height_is_none(tmp_path, scene):
    seq = _with_scene(make_sequence(tmp_path / "00"), scene)
    assert open_sequence(f"synthetic:{seq}").camera_height is None


def test_real_sources_do_not_know_the_height(tmp_path):
    seq = _with_scene(make_sequence(tmp_path / "00"), {"camera_mount": {"height_m": 1.5}})
    assert KittiReader(seq).camera_height is None  # kitti: ignores scene.json
    assert ResizedReader(KittiReader(seq), 0.5).camera_height is None
    assert SequenceReader.camera_height.fget(KittiReader(seq)) is None


@pytest.mark.parametrize(
    "scene,match",
    [
        ("{not json", r"scene.json:1: not valid JSON"),
        ("[1, 2]", "not a JSON object"),
        ({"camera_mount": {"height_m": "tall"}}, "not a number"),
        ({"camera_mount": {"height_m": -1.0}}, "positive"),
    ],
)
def test_bad_scene_json_names_the_file(tmp_path, scene, match):
    seq = _with_scene(make_sequence(tmp_path / "00"), scene)
    with pytest.raises(InputError, match=match) as err:
        _ = open_sequence(f"synthetic:{seq}").camera_height
    assert "scene.json" in str(err.value)
