"""AirSimReader: NED body poses → camera-axes poses, on recordings written in tmp_path."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

import pairvo.pipelines.readers.base as base
from pairvo.core.errors import InputError
from pairvo.core.geometry import matrix_to_rotvec, relative_poses
from pairvo.pipelines.readers import AirSimReader, CameraIntrinsics


def make_rec(
    root: Path, yaw_rate: float = 0.0, heading: float = 0.0, header: str | None = None, wxyz: bool = False, n: int = 4
) -> Path:
    """Body flies 2 m per frame along its heading (NED), yawing ``yaw_rate`` rad per frame."""
    (root / "images").mkdir(parents=True)
    lines = [] if header is None else [header]
    for i in range(n):
        yaw = heading + i * yaw_rate
        x, y = 2.0 * i * np.cos(heading), 2.0 * i * np.sin(heading)
        q = [0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]  # x y z w, about NED z (down)
        qs = [q[3], *q[:3]] if wxyz else q
        name = f"img_0_0_{1000 + 50 * i}.png"
        cv2.imwrite(str(root / "images" / name), np.full((36, 64), 20 * i, np.uint8))
        prefix = "Drone1\t" if header and header.startswith("VehicleName") else ""
        lines.append(prefix + "\t".join(map(str, [1000 + 50 * i, x, y, -3.0, *qs, name])))
    (root / "airsim_rec.txt").write_text("\n".join(lines) + "\n")
    return root


def test_forward_flight_is_camera_plus_z(tmp_path):
    r = AirSimReader(make_rec(tmp_path / "rec"))
    assert len(r) == 4
    np.testing.assert_allclose(r.timestamps, [1.0, 1.05, 1.1, 1.15])  # milliseconds → seconds
    # camera axes at identity attitude: x right = east (NED y), y down = NED z, z forward = north
    np.testing.assert_allclose(r.poses[0][:3, :3], [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-12)
    rel = relative_poses(r.poses)
    np.testing.assert_allclose(rel[:, :3, 3], np.tile([0, 0, 2.0], (3, 1)), atol=1e-9)
    np.testing.assert_allclose(r.poses[:, :3, 3], [[0, 0, -3], [2, 0, -3], [4, 0, -3], [6, 0, -3]], atol=1e-9)


def test_heading_and_yaw_map_to_camera_axes(tmp_path):
    # heading east (yaw +90° about NED down) and turning right: still +z forward; yaw is about camera +y (down)
    r = AirSimReader(make_rec(tmp_path / "rec", heading=np.pi / 2))
    rel = relative_poses(r.poses)
    np.testing.assert_allclose(rel[:, :3, 3], np.tile([0, 0, 2.0], (3, 1)), atol=1e-9)
    np.testing.assert_allclose(r.poses[0][:3, 2], [0, 1, 0], atol=1e-12)  # optical axis points east
    turning = AirSimReader(make_rec(tmp_path / "turn", yaw_rate=0.1))
    np.testing.assert_allclose(
        matrix_to_rotvec(relative_poses(turning.poses)[:, :3, :3]), np.tile([0, 0.1, 0], (3, 1)), atol=1e-9
    )


def test_airsim_header_with_named_columns(tmp_path):
    plain = AirSimReader(make_rec(tmp_path / "a", heading=0.7, yaw_rate=0.2))
    header = "VehicleName\tTimeStamp\tPOS_X\tPOS_Y\tPOS_Z\tQ_W\tQ_X\tQ_Y\tQ_Z\tImageFile"
    named = AirSimReader(make_rec(tmp_path / "b", heading=0.7, yaw_rate=0.2, header=header, wxyz=True))
    np.testing.assert_allclose(named.poses, plain.poses, atol=1e-12)
    skipped = AirSimReader(
        make_rec(tmp_path / "c", heading=0.7, yaw_rate=0.2, header="TimeStamp x y z qx qy qz qw file")
    )
    np.testing.assert_allclose(skipped.poses, plain.poses, atol=1e-12)


def test_intrinsics_default_and_override(tmp_path, monkeypatch):
    root = make_rec(tmp_path / "rec")
    decodes = []
    real_imdecode = cv2.imdecode
    monkeypatch.setattr(base.cv2, "imdecode", lambda *a: decodes.append(1) or real_imdecode(*a))
    r = AirSimReader(root)
    assert decodes == []  # lazy: the size is read from the first image on demand, once
    k = r.intrinsics
    _ = r.intrinsics  # a second read decodes nothing more
    assert len(decodes) == 1
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (32, 32, 32, 18, 64, 36)
    mine = CameraIntrinsics(50, 50, 31.5, 17.5, 64, 36)
    assert AirSimReader(tmp_path / "rec", intrinsics=mine).intrinsics == mine
    img = r.read_image(2)
    assert img.shape == (36, 64) and img.dtype == np.uint8 and img[0, 0] == 40


def test_errors(tmp_path):
    root = make_rec(tmp_path / "rec")
    rec = root / "airsim_rec.txt"
    rec.write_text(rec.read_text() + "1300 1 2 3 0 0 0 1\n")
    with pytest.raises(InputError, match=r"airsim_rec\.txt:5: expected 9 fields"):
        AirSimReader(root)
    rec.write_text("1000 0 0 0 0 0 0 0 a.png\n")
    with pytest.raises(InputError, match=r"airsim_rec\.txt:1: quaternion norm"):
        AirSimReader(root)
    rec.write_text("1000 0 0 0 0 0 0 1 a.png\n900 0 0 0 0 0 0 1 b.png\n")  # out of order: sorted (issue 12)
    assert AirSimReader(root)._files == ["b.png", "a.png"]
    (root / "images").rename(root / "imgs")
    with pytest.raises(InputError, match="missing image folder images/"):
        AirSimReader(root)
    with pytest.raises(InputError, match="airsim_rec.txt: missing"):
        AirSimReader(tmp_path)
