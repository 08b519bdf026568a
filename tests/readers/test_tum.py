"""TumReader on small TUM RGB-D layouts written in tmp_path."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

import pairvo.pipelines.readers.base as base
from pairvo.core.errors import InputError
from pairvo.core.geometry import make_pose, rotvec_to_matrix
from pairvo.core.trajectory_io import Trajectory, write_tum
from pairvo.pipelines.readers import CameraIntrinsics, TumReader

T0 = 1305031102.0


def make_tum(root: Path, n: int = 5, gt_range: tuple[float, float] | None = (0.0, 1.0)) -> Path:
    """``n`` colour 32x24 frames at 30 Hz; ground truth at 100 Hz over ``gt_range`` s, or none."""
    (root / "rgb").mkdir(parents=True)
    lines = ["# color images", "# file: 'rgbd_dataset_freiburg1_xyz.bag'", "# timestamp filename"]
    for i in range(n):
        img = np.zeros((24, 32, 3), np.uint8)
        img[..., 2] = 10 * i  # red channel only: grayscale must convert, not pick a channel
        name = f"rgb/{T0 + i / 30:.6f}.png"
        cv2.imwrite(str(root / name), img)
        lines.append(f"{T0 + i / 30:.6f} {name}")
    (root / "rgb.txt").write_text("\n".join(lines) + "\n")
    if gt_range is not None:
        t = T0 + np.arange(*gt_range, 0.01)
        poses = make_pose(rotvec_to_matrix(np.outer(t - T0, [0, 0.5, 0])), np.outer(t - T0, [1.0, 0, 0]))
        write_tum(root / "groundtruth.txt", Trajectory(poses, t))
    return root


def test_freiburg_defaults_and_ground_truth(tmp_path, monkeypatch):
    root = make_tum(tmp_path / "rgbd_dataset_freiburg1_xyz")
    decodes = []
    real_imdecode = cv2.imdecode
    monkeypatch.setattr(base.cv2, "imdecode", lambda *a: decodes.append(1) or real_imdecode(*a))
    r = TumReader(root)
    assert len(r) == 5 and r.dropped == 0
    assert decodes == []  # lazy: nothing decoded until the size is needed
    _ = r.intrinsics
    _ = r.intrinsics  # a second read decodes nothing more
    assert len(decodes) == 1
    assert "freiburg1 factory calibration" in r.intrinsics_from  # undistorted: tests/readers/test_tum_calibration.py
    k = TumReader(root, undistort=False).intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (517.3, 516.5, 318.6, 255.3, 32, 24)
    assert r.poses.shape == (5, 4, 4)
    # frame i is at i/30 s; the nearest 100 Hz ground truth is within 5 ms of it
    np.testing.assert_allclose(r.poses[:, 0, 3], np.arange(5) / 30, atol=6e-3)
    np.testing.assert_allclose(r.timestamps - T0, np.arange(5) / 30, atol=1e-6)
    img = r.read_image(3)
    assert img.shape == (24, 32) and img.dtype == np.uint8
    assert abs(int(img[0, 0]) - 0.299 * 30) <= 1.5


def test_partial_ground_truth_keeps_matched_frames(tmp_path):
    r = TumReader(make_tum(tmp_path / "rgbd_dataset_freiburg2_desk", n=6, gt_range=(0.06, 1.0)))
    assert len(r) == 4 and r.dropped == 2  # frames at 0 and 1/30 s have no pose within 20 ms
    np.testing.assert_allclose(r.timestamps - T0, np.arange(2, 6) / 30, atol=1e-6)
    assert r.poses.shape == (4, 4, 4)
    assert TumReader(r.root, undistort=False).intrinsics.fx == 520.9
    assert abs(int(r.read_image(0)[0, 0]) - 0.299 * 20) <= 1.5  # the first kept frame is frame 2


def test_no_matching_ground_truth_keeps_all_frames(tmp_path):
    r = TumReader(make_tum(tmp_path / "freiburg3_walk", gt_range=(5.0, 6.0)))
    assert len(r) == 5 and r.poses is None
    assert TumReader(make_tum(tmp_path / "freiburg3_x", gt_range=None)).poses is None


def test_intrinsics_sources(tmp_path):
    root = make_tum(tmp_path / "my_sequence")
    with pytest.raises(InputError, match="no intrinsics.*camera.txt"):
        TumReader(root)
    explicit = CameraIntrinsics(100, 100, 16, 12, 32, 24)
    assert TumReader(root, intrinsics=explicit).intrinsics == explicit
    (root / "camera.txt").write_text("# fx fy cx cy\n400 410 15.5 11.5\n")
    k = TumReader(root).intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (400, 410, 15.5, 11.5, 32, 24)
    assert TumReader(root, intrinsics=explicit).intrinsics == explicit  # explicit wins


def test_gt_quaternion_is_read_as_xyzw(tmp_path):
    root = make_tum(tmp_path / "freiburg1_rot", gt_range=None)
    h = np.sqrt(0.5)  # 90 degrees about z: qx qy qz qw = 0 0 h h
    (root / "groundtruth.txt").write_text("".join(f"{T0 + i / 30:.6f} 1 2 3 0 0 {h} {h}\n" for i in range(5)))
    r = TumReader(root)
    np.testing.assert_allclose(r.poses[2], [[0, -1, 0, 1], [1, 0, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]], atol=1e-9)


@pytest.mark.parametrize(
    "text, match",
    [
        ("1.0 rgb/a.png extra\n", r"rgb\.txt:1: expected 'timestamp filename', got 3"),
        ("# c\nabc rgb/a.png\n", r"rgb\.txt:2: expected a number, got 'abc'"),
        ("# only comments\n", r"rgb\.txt: no images listed"),
    ],
)
def test_bad_rgb_txt(tmp_path, text, match):
    root = tmp_path / "freiburg1"
    root.mkdir()
    (root / "rgb.txt").write_text(text)
    with pytest.raises(InputError, match=match):
        TumReader(root)


def test_missing_rgb_txt(tmp_path):
    with pytest.raises(InputError, match=r"rgb\.txt: missing image list"):
        TumReader(tmp_path)
