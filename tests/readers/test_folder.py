"""ImageFolderReader: natural order, intrinsics from a file or given, optional poses and times."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

import pairvo.pipelines.readers.base as base
from pairvo.core.errors import FrameReadError, InputError
from pairvo.core.trajectory_io import Trajectory, write_kitti, write_tum
from pairvo.pipelines.readers import CameraIntrinsics, ImageFolderReader

K = CameraIntrinsics(100, 100, 15.5, 11.5, 32, 24)


def make_folder(root: Path, names=("img1.png", "img2.jpg", "img10.png")) -> Path:
    """Images whose grey level is 50 × (their position in natural order)."""
    root.mkdir(parents=True)
    for i, name in enumerate(names):
        cv2.imwrite(str(root / name), np.full((24, 32), 50 * i, np.uint8))
    (root / "notes.txt").write_text("not an image")
    return root


def test_natural_order_and_default_timestamps(tmp_path, monkeypatch):
    root = make_folder(tmp_path / "imgs")
    decodes = []
    real_imdecode = cv2.imdecode
    monkeypatch.setattr(base.cv2, "imdecode", lambda *a: decodes.append(1) or real_imdecode(*a))
    r = ImageFolderReader(root, K, fps=4.0)
    assert decodes == []  # lazy
    assert [p.name for p in r.image_paths] == ["img1.png", "img2.jpg", "img10.png"]
    assert [int(np.median(r.read_image(i))) for i in range(3)] == [0, 50, 100]
    np.testing.assert_allclose(r.timestamps, [0, 0.25, 0.5])
    assert r.poses is None and r.intrinsics == K


@pytest.mark.parametrize(
    "text",
    [
        "P0: 100 0 15.5 0 0 100 11.5 0 0 0 1 0\nP1: 100 0 15.5 -50 0 100 11.5 0 0 0 1 0\n",
        "100 0 15.5 0 0 100 11.5 0 0 0 1 0\n",
        "100 0 15.5\n0 100 11.5\n0 0 1\n",
        "100 100 15.5 11.5\n",
    ],
)
def test_intrinsics_from_calibration_file(tmp_path, text):
    calib = tmp_path / "calib.txt"
    calib.write_text(text)
    assert ImageFolderReader(make_folder(tmp_path / "imgs"), calib).intrinsics == K


def test_kitti_poses_and_times(tmp_path):
    root = make_folder(tmp_path / "imgs")
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, 0, 3] = [0, 1, 2]
    write_kitti(tmp_path / "poses.txt", poses)
    (tmp_path / "times.txt").write_text("0.5\n0.7\n0.9\n")
    r = ImageFolderReader(root, K, poses=tmp_path / "poses.txt", times=tmp_path / "times.txt")
    np.testing.assert_allclose(r.poses, poses)
    np.testing.assert_allclose(r.timestamps, [0.5, 0.7, 0.9])
    write_kitti(tmp_path / "short.txt", poses[:2])
    with pytest.raises(InputError, match=r"short\.txt: poses file short\.txt has 2 poses for 3 images"):
        ImageFolderReader(root, K, poses=tmp_path / "short.txt")
    (tmp_path / "times.txt").write_text("0.5\n0.7\n")
    with pytest.raises(InputError, match=r"times\.txt.*2 timestamps for 3 images"):
        ImageFolderReader(root, K, times=tmp_path / "times.txt")


def test_tum_poses_give_timestamps(tmp_path):
    root = make_folder(tmp_path / "imgs")
    poses = np.tile(np.eye(4), (3, 1, 1))
    write_tum(tmp_path / "gt.tum", Trajectory(poses, np.array([10.0, 10.1, 10.2])))
    r = ImageFolderReader(root, K, poses=tmp_path / "gt.tum", pose_format="tum")
    np.testing.assert_allclose(r.timestamps, [10.0, 10.1, 10.2])
    np.testing.assert_allclose(r.poses, poses, atol=1e-12)
    with pytest.raises(InputError, match="unknown trajectory format 'g2o'"):
        ImageFolderReader(root, K, poses=tmp_path / "gt.tum", pose_format="g2o")


def test_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        ImageFolderReader(tmp_path / "nope", K)
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no images"):
        ImageFolderReader(tmp_path / "empty", K)
    root = make_folder(tmp_path / "imgs")
    with pytest.raises(InputError, match="--calib FILE or --fx --fy --cx --cy"):
        ImageFolderReader(root, None)
    with pytest.raises(InputError, match=r"calib\.txt: missing calibration file"):
        ImageFolderReader(root, tmp_path / "calib.txt")
    (root / "img2.jpg").write_bytes(b"\xff\xd8\xff\xe0 truncated")
    with pytest.raises(FrameReadError, match=r"img2\.jpg"):
        ImageFolderReader(root, K).read_image(1)
