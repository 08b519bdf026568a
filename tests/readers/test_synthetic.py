"""SyntheticReader: a rendered sequence read as KITTI, plus what its scene.json knows (the camera height)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_kitti import make_sequence

from pairvo.core.errors import InputError
from pairvo.pipelines.readers import KittiReader, ResizedReader, SequenceReader, SyntheticReader, open_sequence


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
    assert r.camera_height_m == pytest.approx(1.83)
    assert r.scene["camera_mount"]["pitch_deg"] == pytest.approx(-1.2)
    assert ResizedReader(r, 0.5).camera_height_m == pytest.approx(1.83)
    assert len(r) == 5 and r.read_image(0).shape == (10, 20)


def test_sequences_rendered_before_mounts_give_their_fixed_height(tmp_path):
    seq = _with_scene(make_sequence(tmp_path / "00"), {"camera": {"height_m": 1.65, "fps": 10.0}})
    assert open_sequence(f"synthetic:{seq}").camera_height_m == pytest.approx(1.65)


@pytest.mark.parametrize("scene", [None, {"camera": {"fps": 10.0}}, {}])
def test_no_known_height_is_none(tmp_path, scene):
    seq = _with_scene(make_sequence(tmp_path / "00"), scene)
    assert open_sequence(f"synthetic:{seq}").camera_height_m is None


def test_real_sources_do_not_know_the_height(tmp_path):
    seq = _with_scene(make_sequence(tmp_path / "00"), {"camera_mount": {"height_m": 1.5}})
    assert KittiReader(seq).camera_height_m is None  # kitti: ignores scene.json
    assert ResizedReader(KittiReader(seq), 0.5).camera_height_m is None
    assert SequenceReader.camera_height_m.fget(KittiReader(seq)) is None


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
        _ = open_sequence(f"synthetic:{seq}").camera_height_m
    assert "scene.json" in str(err.value)


# ------------------------------------------------------------------- a damaged scene.json (issue 24)

#: the scene.json synthesize writes for make_sequence's 5 frames and calib.txt (the keys that matter here)
GOOD_SCENE = {
    "scenario": "park",
    "split": "test",
    "sequence": "00",
    "frames": 5,
    "camera": {"fx": 707.0912, "fy": 707.0912, "cx": 601.8873, "cy": 183.1104, "width": 20, "height": 10},
    "camera_mount": {"height_m": 1.297, "pitch_deg": 0.0, "roll_deg": 0.0},
    "generator_version": "pairvo-synth-4",
    "fingerprint": "0123456789abcdef",
    "synthetic": True,
}


def test_a_complete_scene_json_reads(tmp_path):
    seq = _with_scene(make_sequence(tmp_path / "00"), json.dumps(GOOD_SCENE, indent=1))
    assert open_sequence(f"synthetic:{seq}").scene["frames"] == 5


@pytest.mark.parametrize(
    "edit,line,match",
    [
        # what `vo-infer --out <sequence>/scene` left before outputs were guarded: the run record
        (lambda s: {"trajectory": "scene", "model": "run", "n_poses": 5}, 2, "unknown key 'model'"),
        (lambda s: {**s, "frames": 7}, None, "frames is 7 but image_0/ holds 5 images"),
        (lambda s: {**s, "frames": "5"}, None, "frames must be a JSON int"),
        (lambda s: {**s, "split": 3}, None, "split must be a JSON string"),
        (lambda s: {**s, "camera": {**s["camera"], "fx": 500.0}}, None, "camera.fx is 500 but calib.txt gives 707.091"),
        (lambda s: {**s, "camera": {**s["camera"], "width": 20.5}}, None, "camera.width must be a whole number"),
        (lambda s: {**s, "camera": {**s["camera"], "height_m": True}}, None, "camera.height_m must be a number"),
        (lambda s: {**s, "camera": [1, 2]}, None, "camera must be a JSON object"),
        (lambda s: {**s, "fram": 5}, None, r"unknown key 'fram' \(did you mean 'frames'\?\)"),
    ],
)
def test_a_damaged_scene_json_is_refused_naming_file_and_line(tmp_path, edit, line, match):
    text = json.dumps(edit(GOOD_SCENE), indent=1, sort_keys=True)
    seq = _with_scene(make_sequence(tmp_path / "00"), text)
    with pytest.raises(InputError, match=match) as err:
        open_sequence(f"synthetic:{seq}")
    assert err.value.path == str(seq / "scene.json")
    assert err.value.line is not None  # every check names the line of its key
    if line is not None:
        assert err.value.line == line


def test_a_scene_json_with_broken_syntax_names_its_line(tmp_path):
    text = json.dumps(GOOD_SCENE, indent=1).replace('"frames": 5,', '"frames": 5,,')
    seq = _with_scene(make_sequence(tmp_path / "00"), text)
    with pytest.raises(InputError, match="not valid JSON") as err:
        open_sequence(f"synthetic:{seq}")
    assert err.value.line == text.splitlines().index(' "frames": 5,,') + 1
