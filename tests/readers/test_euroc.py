"""EurocReader on a small EuRoC MAV layout written in tmp_path."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from pairvo.core.errors import FrameReadError, InputError
from pairvo.core.geometry import make_pose, relative_poses
from pairvo.pipelines.readers import EurocReader

NS0 = 1403636579763555584
STEP = 50_000_000  # 20 Hz
# Camera axes in an x-forward, y-left, z-up body: camera x = -body y, y = -body z, z = body x.
R_BS = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
T_BS = make_pose(R_BS, [0.1, -0.05, 0.02])
YAW = np.deg2rad(30)
R_WB = np.array([[np.cos(YAW), -np.sin(YAW), 0], [np.sin(YAW), np.cos(YAW), 0], [0, 0, 1]])
DIST = [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]


def sensor_yaml(dist=DIST, resolution=(40, 30), extra="") -> str:
    data = ", ".join(f"{x:.12g}" for x in T_BS.ravel())
    return (
        f"%YAML:1.0\n# General sensor definitions.\nsensor_type: camera\n"
        f"T_BS:\n  cols: 4\n  rows: 4\n  data: [{data}]\nrate_hz: 20\n"
        f"resolution: [{resolution[0]}, {resolution[1]}]\ncamera_model: pinhole\n"
        f"intrinsics: [30.0, 31.0, 20.0, 15.0] #fu, fv, cu, cv\n"
        f"distortion_model: radial-tangential\ndistortion_coefficients: {list(dist)}\n{extra}"
    )


def make_euroc(root: Path, n: int = 6, gt_start_ns: int = NS0 + STEP, dist=DIST) -> Path:
    """``n`` 40x30 checkerboard frames at 20 Hz; the body flies forward at 1 m/s, yawed 30 degrees."""
    cam = root / "mav0" / "cam0"
    (cam / "data").mkdir(parents=True)
    board = cv2.resize(
        ((np.indices((6, 8)).sum(0) % 2) * 255).astype(np.uint8), (40, 30), interpolation=cv2.INTER_NEAREST
    )
    rows = ["#timestamp [ns],filename"]
    for i in range(n):
        cv2.imwrite(str(cam / "data" / f"{NS0 + i * STEP}.png"), board)
        rows.append(f"{NS0 + i * STEP},{NS0 + i * STEP}.png")
    (cam / "data.csv").write_text("\n".join(rows) + "\n")
    (cam / "sensor.yaml").write_text(sensor_yaml(dist))
    gt = root / "mav0" / "state_groundtruth_estimate0"
    gt.mkdir()
    qw, qz = np.cos(YAW / 2), np.sin(YAW / 2)
    lines = [
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
        "v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1]"
    ]
    for ns in range(gt_start_ns, NS0 + n * STEP, 5_000_000):  # 200 Hz
        s = (ns - NS0) * 1e-9
        lines.append(f"{ns},{s * np.cos(YAW)},{s * np.sin(YAW)},1.5,{qw},0,0,{qz},1,0,0")
    (gt / "data.csv").write_text("\n".join(lines) + "\n")
    return root


def test_timestamps_association_and_pose_convention(tmp_path):
    r = EurocReader(make_euroc(tmp_path / "MH_01_easy"))
    assert len(r) == 5 and r.dropped == 1  # frame 0 precedes the ground truth
    np.testing.assert_allclose(r.timestamps, (NS0 + np.arange(1, 6) * STEP) * 1e-9)
    assert r.timestamps[0] == pytest.approx(1403636579.813555584, abs=1e-6)
    assert r.poses.shape == (5, 4, 4)
    # camera pose = T_world_body @ T_BS, with the quaternion read as w x y z
    T_wb = make_pose(R_WB, [0.05 * np.cos(YAW), 0.05 * np.sin(YAW), 1.5])
    np.testing.assert_allclose(r.poses[0][:3, :3], R_WB @ R_BS, atol=1e-9)
    np.testing.assert_allclose(r.poses[0], T_wb @ T_BS, atol=1e-9)
    # flying forward along the body x axis is moving along +z in the camera's own axes
    rel = relative_poses(r.poses)
    np.testing.assert_allclose(rel[:, :3, 3], np.tile([0, 0, 0.05], (4, 1)), atol=1e-3)
    np.testing.assert_allclose(rel[:, :3, :3], np.tile(np.eye(3), (4, 1, 1)), atol=1e-9)


def test_intrinsics_and_undistortion(tmp_path):
    r = EurocReader(make_euroc(tmp_path / "V1_01"))
    k = r.intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (30.0, 31.0, 20.0, 15.0, 40, 30)
    raw = cv2.imread(str(tmp_path / "V1_01" / "mav0" / "cam0" / "data" / f"{NS0 + STEP}.png"), cv2.IMREAD_GRAYSCALE)
    img = r.read_image(0)
    assert img.shape == (30, 40) and img.dtype == np.uint8
    expected = cv2.undistort(raw, k.K, np.array(DIST))
    assert np.abs(img.astype(int) - expected).max() <= 2
    assert np.abs(img.astype(int) - raw).mean() > 5  # it did change the image
    raw_reader = EurocReader(tmp_path / "V1_01", undistort=False)
    np.testing.assert_array_equal(raw_reader.read_image(0), raw)


def test_no_ground_truth(tmp_path):
    root = make_euroc(tmp_path / "seq", dist=[0, 0, 0, 0])
    (root / "mav0" / "state_groundtruth_estimate0" / "data.csv").unlink()
    r = EurocReader(root)
    assert len(r) == 6 and r.poses is None
    assert r.read_image(5).shape == (30, 40)


def test_errors(tmp_path):
    with pytest.raises(InputError, match="must contain mav0"):
        EurocReader(tmp_path)
    root = make_euroc(tmp_path / "seq")
    sensor = root / "mav0" / "cam0" / "sensor.yaml"
    sensor.write_text(sensor_yaml().replace("intrinsics:", "intrinsic:"))
    with pytest.raises(InputError, match=r"sensor\.yaml: 'intrinsics' must be a list of 4 numbers"):
        EurocReader(root)
    sensor.write_text(sensor_yaml(extra="bad: [1, 2\n"))
    with pytest.raises(InputError, match=r"sensor\.yaml:\d+: not valid YAML"):
        EurocReader(root)
    sensor.write_text(sensor_yaml(resolution=(50, 30)))
    with pytest.raises(FrameReadError, match="image is 40x30, sensor.yaml says 50x30"):
        EurocReader(root).read_image(0)
    sensor.write_text(sensor_yaml())
    csv = root / "mav0" / "cam0" / "data.csv"
    csv.write_text(csv.read_text() + "12.5,x.png\n")
    with pytest.raises(InputError, match=r"data\.csv:8: expected an integer timestamp"):
        EurocReader(root)


def test_bad_ground_truth_row(tmp_path):
    root = make_euroc(tmp_path / "seq")
    gt = root / "mav0" / "state_groundtruth_estimate0" / "data.csv"
    lines = gt.read_text().splitlines()
    lines[3] = lines[3].replace(",1.5,", ",nope,")
    gt.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"state_groundtruth_estimate0/data\.csv:4: expected a number, got 'nope'"):
        EurocReader(root)
