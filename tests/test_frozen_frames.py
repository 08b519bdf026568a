"""Frozen frames (issue 24): a camera that does not move stays put, whatever the model.

Copies of one real KITTI 06 frame give pairs without image motion (``no_motion``): the model's
output there is its learned prior, so the pose must hold still over them (pairvo.models.motion_rules),
streaming (both backends, every shipped model) and offline (evaluate) alike, and vo-infer's summary
must say so. The frames are halved once (613x185, the shipped models' width within 5 %, so nothing
is resized again) and the copies are hard links, which keeps 100 copies fast.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from pairvo.core.geometry import rotation_angle
from pairvo.core.trajectory_io import read_kitti_poses, read_tum
from pairvo.features.preset import load_feature_preset
from pairvo.models.motion_rules import held_still, trajectory_steps
from pairvo.models.pretrained import SHIPPED, shipped_dir
from pairvo.pipelines.infer import cli
from pairvo.pipelines.readers import KittiReader

pytestmark = pytest.mark.shared_data

#: the frozen frame: a suburban street with parked cars (plenty of features, so every pair matches)
FROZEN = 10


def halved_kitti(clip: Path, root: Path, frames: list[int]) -> Path:
    """A KITTI-layout sequence whose frame k is ``clip``'s frame ``frames[k]`` at half size (each
    distinct frame written once, repeats hard-linked), with the halved P0, 10 Hz times and the
    clip's ground-truth rows for those frames."""
    clip_reader = KittiReader(clip)
    K = clip_reader.intrinsics.scaled(0.5)
    images = root / "image_0"
    images.mkdir(parents=True)
    written: dict[int, Path] = {}
    for k, f in enumerate(frames):
        dest = images / f"{k:06d}.png"
        if f in written:
            os.link(written[f], dest)
            continue
        img = cv2.imread(str(clip / "image_0" / f"{f:06d}.png"), cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(str(dest), cv2.resize(img, (K.width, K.height), interpolation=cv2.INTER_AREA))
        written[f] = dest
    P0 = [K.fx, 0, K.cx, 0, 0, K.fy, K.cy, 0, 0, 0, 1, 0]
    (root / "calib.txt").write_text("P0: " + " ".join(f"{v:.12e}" for v in P0) + "\n")
    (root / "times.txt").write_text("".join(f"{0.1 * k:.6e}\n" for k in range(len(frames))))
    rows = (clip / "poses.txt").read_text().splitlines()
    (root / "poses.txt").write_text("".join(rows[f] + "\n" for f in frames))
    return root


@pytest.fixture(scope="module")
def frozen(shared_data, tmp_path_factory) -> dict[int, Path]:
    """copies → a KITTI-layout folder of that many copies of frame :data:`FROZEN` (its image_0 is
    the plain image folder the issue gave vo-infer)."""
    clip = shared_data / "kitti" / "06-clip"
    root = tmp_path_factory.mktemp("frozen")
    return {n: halved_kitti(clip, root / f"x{n}", [FROZEN] * n) for n in (2, 10, 100)}


def run_vo(capsys, model: str, source: str, out: Path, *extra: str) -> str:
    rc = cli(["--model", model, "--input", source, "--out", str(out), "--no-progress", *extra])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    return captured.out


def assert_at_start(path: Path) -> None:
    """Every pose within 1 mm and 1e-6 rad of the first (the identity)."""
    traj = read_tum(path)
    assert np.abs(traj.poses[:, :3, 3]).max() < 1e-3, traj.poses[-1]
    assert max(rotation_angle(p[:3, :3]) for p in traj.poses) < 1e-6


CASES = (
    [(m, 2, "torch") for m in SHIPPED]
    + [(m, 10, b) for m in SHIPPED for b in ("torch", "onnx")]
    + [(m, 100, "onnx") for m in SHIPPED]
)


@pytest.mark.parametrize(("model", "copies", "backend"), CASES, ids=[f"{m}-{n}-{b}" for m, n, b in CASES])
def test_frozen_frames_leave_the_pose_at_the_start(frozen, model, copies, backend, tmp_path, capsys):
    """Done-when: 2, 10 and 100 copies of a real frame, every shipped model: the final pose is within
    1 mm of the start and the summary says the camera did not move (landed code: 2.53 m with `all`)."""
    out = tmp_path / "frozen.txt"
    text = run_vo(
        capsys, model, str(frozen[copies] / "image_0"), out, "--calib", str(frozen[copies] / "calib.txt"),
        "--backend", backend,
    )  # fmt: skip
    assert_at_start(out)
    assert f"the camera did not move: all {copies - 1} pair(s) are without image motion (no_motion)" in text
    record = json.loads(out.with_name(out.name + ".json").read_text())
    assert record["status"] == {"no_motion": copies - 1} and record["frames"] == copies


def test_the_issues_case_full_size_frames_resized_by_the_default_model(shared_data, tmp_path, capsys):
    """The issue's run: ten full-size copies (1226x370, halved on the way to the model), default model."""
    clip = shared_data / "kitti" / "06-clip"
    folder = tmp_path / "images"
    folder.mkdir()
    for k in range(10):
        (folder / f"{k:06d}.png").symlink_to(clip / "image_0" / f"{FROZEN:06d}.png")  # any filesystem
    out = tmp_path / "frozen.txt"
    text = run_vo(capsys, "all", str(folder), out, "--calib", str(clip / "calib.txt"))
    assert_at_start(out)
    assert "the camera did not move: all 9 pair(s)" in text


def test_a_stop_holds_the_pose_and_the_drive_goes_on(shared_data, tmp_path, capsys):
    """Drive, stop for four frames, drive on: the pose does not move during the stop, moves before
    and after it, and the summary counts the pairs held still."""
    seq = halved_kitti(shared_data / "kitti" / "06-clip", tmp_path / "seq", [0, 1, 2, 3, 3, 3, 3, 4, 5])
    out = tmp_path / "stop.txt"
    text = run_vo(capsys, "all", f"kitti:{seq}", out, "--format", "kitti")
    poses = read_kitti_poses(out)
    assert "3 pair(s) without image motion (no_motion): the pose held still over them" in text
    np.testing.assert_array_equal(poses[3], poses[6])
    moved = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    assert (moved[:3] > 0.05).all() and (moved[6:] > 0.05).all(), moved  # a car at ~0.6 m per frame


def test_offline_evaluate_holds_still_as_streaming_does(shared_data, tmp_path, capsys):
    """The offline path (extract-features + evaluate) composes the same held-still trajectory as
    vo-infer: the rule is applied once, in pairvo.models.motion_rules, by both."""
    from pairvo.models.data import load_split
    from pairvo.models.train import load_model, predict_sequence
    from pairvo.pipelines.evaluate import evaluate_model
    from pairvo.pipelines.extraction.extract import extract_features
    from pairvo.pipelines.extraction.sources import Source

    seq = halved_kitti(shared_data / "kitti" / "06-clip", tmp_path / "seq", [0, 1, 2, 3, 3, 3, 3, 4, 5])
    conf, chunk = load_feature_preset("sift")  # the shipped models' preset
    features = extract_features(
        conf, [Source(f"kitti:{seq}", "kitti", "test")], tmp_path / "features", chunk, workers=1, progress=False
    )
    run = shipped_dir("park")
    report = evaluate_model(run, features, "test", ["kitti"], out_dir=tmp_path / "eval")
    offline = read_kitti_poses(report.sequences[0].files["est_kitti"])
    np.testing.assert_array_equal(offline[3], offline[6])

    # the model's own output over the stop is not zero: the rule, not the model, holds the pose
    net, meta = load_model(run)
    tensors = load_split(features, ["kitti"], "test", meta["feature_spec"]["tokens_per_pair"])[0]
    raw = predict_sequence(net, tensors)
    assert held_still(tensors.pairs).tolist() == [False] * 3 + [True] * 3 + [False] * 2
    assert np.linalg.norm(raw[3:6, :3], axis=1).min() > 1e-3
    np.testing.assert_array_equal(trajectory_steps(raw, tensors.pairs, heights=tensors.height_scale()[:, 0])[3:6], 0.0)

    out = tmp_path / "stream.txt"
    run_vo(capsys, "park", f"kitti:{seq}", out, "--format", "kitti")
    np.testing.assert_allclose(read_kitti_poses(out), offline, atol=1e-5)


def test_held_still_reads_the_status_column_of_the_model_inputs():
    """The rule keys on the pair's no_motion one-hot, in one pair's (Fp,) inputs as in a sequence's (P, Fp)."""
    from pairvo.models.feature_spec import PAIR_FEATURES

    pairs = np.zeros((3, len(PAIR_FEATURES)), np.float32)
    pairs[1, PAIR_FEATURES.index("status_no_motion")] = 1.0
    pairs[2, PAIR_FEATURES.index("status_ok")] = 1.0
    pairs[2, PAIR_FEATURES.index("road_step_fused")] = 1.5  # a road cue the step lies within
    pairs[2, PAIR_FEATURES.index("road_step_fused_sigma")] = 0.5
    assert held_still(pairs).tolist() == [False, True, False]
    assert bool(held_still(pairs[1])) and not bool(held_still(pairs[2]))
    motion = np.ones((3, 6))
    steps = trajectory_steps(motion, pairs, heights=1.0)
    assert steps[1].tolist() == [0.0] * 6 and steps[0].tolist() == steps[2].tolist() == [1.0] * 6
    assert motion[1].tolist() == [1.0] * 6  # a copy: the model's output is left as it was
    assert trajectory_steps(motion[1], pairs[1], heights=1.0).tolist() == [0.0] * 6
