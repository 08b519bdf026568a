"""vo-infer's scales: --scale resizes frames and intrinsics, frames default to the model's training
width, and the camera height scales the trajectory exactly."""

from __future__ import annotations

import json

import numpy as np
import pytest
from infer_helpers import CX, CY, FX, FY, INTRINSICS, folder_reader, save_untrained

from pairvo.core.trajectory_io import read_kitti_poses
from pairvo.pipelines.infer import cli, infer


def test_scale_resizes_frames_and_intrinsics(orb_run, frames, tmp_path, capsys):
    from pairvo.pipelines.readers import ResizedReader

    reader = folder_reader(frames)
    half = ResizedReader(reader, 0.5)
    assert half.read_image(0).shape == (reader.intrinsics.height // 2, reader.intrinsics.width // 2)
    assert half.intrinsics.fx == pytest.approx(reader.intrinsics.fx * half.intrinsics.width / reader.intrinsics.width)
    out = tmp_path / "half.txt"
    assert (
        cli(
            [
                "--model",
                str(orb_run),
                "--input",
                str(frames),
                *INTRINSICS,
                "--scale",
                "0.5",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert len(out.read_text().splitlines()) == 10
    assert (
        cli(
            [
                "--model",
                str(orb_run),
                "--input",
                str(frames),
                *INTRINSICS,
                "--scale",
                "0",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 2
    )  # refused at parse time
    assert "--scale: expected a finite number > 0" in capsys.readouterr().err


def test_camera_height_scales_the_trajectory_exactly(orb_run, frames, tmp_path):
    """The model works in camera heights: twice the height, every translation twice as long."""
    base = infer(orb_run, folder_reader(frames), tmp_path / "h1.txt", "kitti", camera_height_m=1.3)
    double = infer(orb_run, folder_reader(frames), tmp_path / "h2.txt", "kitti", camera_height_m=2.6)
    np.testing.assert_allclose(double.poses[:, :3, 3], 2 * base.poses[:, :3, 3], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(double.poses[:, :3, :3], base.poses[:, :3, :3])
    assert np.linalg.norm(base.poses[-1, :3, 3]) > 0
    record = json.loads((tmp_path / "h2.txt.json").read_text())  # the height goes with the trajectory
    assert record["camera_height_m"] == 2.6 and record["trajectory"] == "h2.txt"


def test_frames_are_resized_to_the_models_training_width(frames, tmp_path, caplog):
    """A model trained on 160-px-wide images: full-size frames with no --scale equal --scale 0.5."""
    run = save_untrained(
        tmp_path / "half-run",
        camera={"fx": FX / 2, "fy": FY / 2, "cx": CX / 2, "cy": CY / 2, "width": 160, "height": 120},
    )
    auto_out, explicit_out = tmp_path / "auto.txt", tmp_path / "explicit.txt"
    args = [
        "--model",
        str(run),
        "--input",
        str(frames),
        *INTRINSICS,
        "--format",
        "kitti",
        "--no-progress",
    ]
    with caplog.at_level("INFO", logger="pairvo"):
        assert cli(args + ["--out", str(auto_out)]) == 0
    assert "towards the model's training width 160" in caplog.text
    assert cli(args + ["--scale", "0.5", "--out", str(explicit_out)]) == 0
    auto, explicit = read_kitti_poses(auto_out), read_kitti_poses(explicit_out)
    np.testing.assert_allclose(auto, explicit, atol=1e-6)
    assert json.loads((tmp_path / "auto.txt.json").read_text())["scale"] == 0.5
    assert json.loads((tmp_path / "auto.txt.json").read_text())["frame_size"] == [160, 120]


def test_resize_factor_prefers_no_resampling_and_exact_halves():
    from pairvo.models.session import resize_factor

    assert resize_factor(613, 620) == 1.0  # within 5 %: the model is focal-length normalised
    assert resize_factor(1226, 620) == 0.5  # 613 px: an exact box filter, within 5 % of 620
    assert resize_factor(1920, 620) == pytest.approx(1 / 3)
    assert resize_factor(1000, 620) == pytest.approx(0.62)  # no 1/k lands near: the plain ratio
    assert resize_factor(300, 620) == pytest.approx(620 / 300)
