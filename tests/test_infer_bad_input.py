"""vo-infer and export-model on bad input (issue 12): one clear line, nothing destroyed."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest
import torch
from cli_assertions import one_line_error, parse_error
from infer_helpers import CX, CY, FX, FY, INTRINSICS, save_untrained, write_video
from scipy.spatial.transform import Rotation

from pairvo.core.trajectory_io import read_tum
from pairvo.models.motion_rules import UNSUPPORTED_HALF_LIFE_S
from pairvo.pipelines.export_model import cli as export_cli
from pairvo.pipelines.infer import cli, infer
from pairvo.pipelines.readers import open_input


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return save_untrained(tmp_path_factory.mktemp("run") / "orb-run")


# ------------------------------------------------------------------------------------------ outputs


def test_output_that_is_the_input_video_is_refused_and_the_video_kept(run_dir, frames, tmp_path, capsys):
    video = tmp_path / "v.avi"
    write_video(video, frames)
    data = video.read_bytes()
    rc = cli(["--model", str(run_dir), "--input", str(video), *INTRINSICS, "--out", str(video), "--no-progress"])
    one_line_error(capsys, rc, "v.avi", "one of the inputs")
    assert video.read_bytes() == data
    link = tmp_path / "link.txt"  # a symlink to the input is the input
    link.symlink_to(video)
    rc = cli(["--model", str(run_dir), "--input", str(video), *INTRINSICS, "--out", str(link), "--no-progress"])
    one_line_error(capsys, rc, "one of the inputs")
    assert video.read_bytes() == data


def test_output_over_the_ground_truth_of_a_kitti_folder_is_refused(run_dir, frames, tmp_path, capsys):
    seq = tmp_path / "seq"
    shutil.copytree(frames, seq / "image_0")
    (seq / "calib.txt").write_text(f"P0: {FX} 0 {CX} 0 0 {FY} {CY} 0 0 0 1 0\n")
    gt = "".join(f"1 0 0 {0.04 * i} 0 1 0 0 0 0 1 {0.25 * i}\n" for i in range(10))
    (seq / "poses.txt").write_text(gt)
    for out in (seq / "poses.txt", seq / "calib.txt", seq / "image_0" / "000003.png", run_dir / "model.pt"):
        before = out.read_bytes()
        rc = cli(["--model", str(run_dir), "--input", f"kitti:{seq}", "--out", str(out), "--no-progress"])
        one_line_error(capsys, rc, str(out), "one of the inputs")
        assert out.read_bytes() == before
    with pytest.raises(Exception, match="one of the inputs"):  # the library refuses it as well
        infer(run_dir, open_input(f"kitti:{seq}"), seq / "poses.txt", progress=False)
    assert (seq / "poses.txt").read_text() == gt


def test_kitti_folder_with_a_short_ground_truth_still_runs(run_dir, frames, tmp_path, capsys, caplog):
    seq = tmp_path / "seq"
    shutil.copytree(frames, seq / "image_0")
    (seq / "calib.txt").write_text(f"P0: {FX} 0 {CX} 0 0 {FY} {CY} 0 0 0 1 0\n")
    (seq / "poses.txt").write_text("".join(f"1 0 0 {0.04 * i} 0 1 0 0 0 0 1 {0.25 * i}\n" for i in range(6)))
    caplog.set_level("WARNING", logger="pairvo")
    reader = open_input(f"kitti:{seq}")
    assert len(reader) == 10 and np.isfinite(reader.poses[:6]).all() and np.isnan(reader.poses[6:]).all()
    assert reader.read_frame(3).pose is not None and reader.read_frame(7).pose is None
    assert any("6 poses for 10 images" in r.getMessage() for r in caplog.records)
    rc = cli(["--model", str(run_dir), "--input", f"kitti:{seq}", "--out", str(tmp_path / "t.txt"), "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    assert len(read_tum(tmp_path / "t.txt")) == 10


def test_interrupted_run_keeps_the_partial_file_and_says_where(run_dir, frames, tmp_path, capsys, monkeypatch):
    from pairvo.pipelines.readers.base import ImageListReader

    out = tmp_path / "t.txt"
    original = ImageListReader.read_image

    def ctrl_c(self, index):
        if index == 6:
            raise KeyboardInterrupt
        return original(self, index)

    monkeypatch.setattr(ImageListReader, "read_image", ctrl_c)
    rc = cli(["--model", str(run_dir), "--input", str(frames), *INTRINSICS, "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 130
    assert err[-1].startswith("vo-infer: interrupted (SIGINT)") and f"{out}.partial" in err[-1], err
    assert not out.exists() and len(read_tum(f"{out}.partial")) == 6


# ------------------------------------------------------------------------------------------ models


def _bad_models(tmp_path):
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"this is not a checkpoint\n" * 40)
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    truncated = tmp_path / "truncated.pt"
    return {"foreign": foreign, "garbage": garbage, "empty": empty, "truncated": truncated}


def test_garbage_empty_truncated_or_foreign_model_is_one_line(run_dir, frames, tmp_path, capsys):
    models = _bad_models(tmp_path)
    data = (run_dir / "model.pt").read_bytes()
    models["truncated"].write_bytes(data[: len(data) // 2])
    for _kind, model in models.items():
        rc = cli(
            [
                "--model",
                str(model),
                "--input",
                str(frames),
                *INTRINSICS,
                "--out",
                str(tmp_path / "t.txt"),
                "--no-progress",
            ]
        )
        one_line_error(capsys, rc, "not a pairvo model", model.name)
        rc = export_cli([str(model), "--out", str(tmp_path / "m.onnx")])
        one_line_error(capsys, rc, "not a pairvo model", model.name)
    assert not (tmp_path / "t.txt").exists() and not (tmp_path / "m.onnx").exists()


def test_a_model_of_another_feature_version_names_the_columns(run_dir, frames, tmp_path, capsys):
    """A run trained by a pairvo whose pair columns differ (one more, one fewer) is refused in one
    line that says which columns and what to do, not a bare mismatch."""
    blob = torch.load(run_dir / "model.pt", map_location="cpu", weights_only=False)
    spec = blob["feature_spec"]
    spec["pair_features"] = [c for c in spec["pair_features"] if c != "brightness0"] + ["road_step_joint"]
    model = tmp_path / "other-version" / "model.pt"
    model.parent.mkdir()
    torch.save(blob, model)
    rc = cli(
        [
            "--model",
            str(model.parent),
            "--input",
            str(frames),
            *INTRINSICS,
            "--out",
            str(tmp_path / "t.txt"),
            "--no-progress",
        ]
    )
    one_line_error(
        capsys,
        rc,
        "other-version",
        "['road_step_joint'] are not computed",
        "['brightness0'] are new",
        "retrain it with train-lstm",
    )
    assert not (tmp_path / "t.txt").exists()


# ------------------------------------------------------------------------------------------ options


@pytest.mark.parametrize(
    "option, value, reason",
    [
        ("--threads", "0", "expected an integer >= 1"),
        ("--threads", "-1", "expected an integer >= 1"),
        ("--max-frames", "0", "two frames make the first pair"),
        ("--max-frames", "-1", "two frames"),
        ("--max-frames", "1", "two frames"),
        ("--scale", "10", "upscaling beyond 4x"),
        ("--scale", "nan", "finite"),
        ("--fps", "0", ">= 0.01"),  # the frame rate range, pairvo.core.limits.FPS_RANGE
        ("--fx", "-300", "> 0"),
        ("--cx", "inf", "finite"),
    ],
)
def test_numeric_options_are_refused_at_parse_time(run_dir, frames, tmp_path, capsys, option, value, reason):
    args = {"--fx": str(FX), "--fy": str(FY), "--cx": str(CX), "--cy": str(CY), option: value}
    rc = cli(
        [
            "--model",
            str(run_dir),
            "--input",
            str(frames),
            *[x for kv in args.items() for x in kv],
            "--out",
            str(tmp_path / "t.txt"),
            "--no-progress",
        ]
    )
    parse_error(capsys, rc, option, reason)
    assert not (tmp_path / "t.txt").exists()


def test_a_scale_that_leaves_no_image_is_refused(run_dir, frames, tmp_path, capsys):
    rc = cli(
        [
            "--model",
            str(run_dir),
            "--input",
            str(frames),
            *INTRINSICS,
            "--scale",
            "0.001",
            "--out",
            str(tmp_path / "t.txt"),
            "--no-progress",
        ]
    )
    one_line_error(capsys, rc, "--scale 0.001", "320x240", "at least 32 px")


# ------------------------------------------------------------------------------------------ frames


@pytest.fixture(scope="module")
def odd_frames(frames, tmp_path_factory):
    """The frames with frame 5 at twice the size (a 640x480 frame among 320x240 ones)."""
    folder = tmp_path_factory.mktemp("odd") / "images"
    shutil.copytree(frames, folder)
    big = cv2.resize(cv2.imread(str(folder / "000005.png"), cv2.IMREAD_GRAYSCALE), (640, 480))
    cv2.imwrite(str(folder / "000005.png"), big)
    return folder


@pytest.mark.parametrize("scale", [None, 0.5], ids=["native", "scaled"])
def test_a_frame_of_another_size_flags_its_pairs(run_dir, odd_frames, tmp_path, caplog, capsys, scale):
    caplog.set_level("WARNING", logger="pairvo")
    res = infer(
        run_dir, open_input(odd_frames, fx=FX, fy=FY, cx=CX, cy=CY), tmp_path / "t.txt", progress=False, scale=scale
    )
    assert res.n_poses == 10
    assert res.status["frame_size_mismatch"] == 2  # pairs 4→5 and 5→6, never stretched to fit
    assert [(i.index, i.kind) for i in res.issues] == [(5, "frame_size_mismatch")]
    warned = [r.getMessage() for r in caplog.records if "000005.png" in r.getMessage()]
    assert len(warned) == 1 and "640x480" in warned[0] and "320x240" in warned[0]


def test_flagged_pairs_move_by_the_last_supported_step_decaying(run_dir, frames, tmp_path, capsys):
    folder = tmp_path / "images"
    shutil.copytree(frames, folder)
    (folder / "000004.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    rc = cli(
        [
            "--model",
            str(run_dir),
            "--input",
            str(folder),
            *INTRINSICS,
            "--out",
            str(tmp_path / "t.txt"),
            "--no-progress",
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    # over the two pairs of the unreadable frame the pose moves by the last ok pair's step (2→3),
    # halving every UNSUPPORTED_HALF_LIFE_S seconds since, and the summary says how far
    traj = read_tum(tmp_path / "t.txt")
    rel = [np.linalg.inv(a) @ b for a, b in zip(traj.poses[:-1], traj.poses[1:])]
    last = rel[2][:3, 3]
    assert np.linalg.norm(last) > 0.01  # the untrained model still steps the ok pairs
    since = np.cumsum(np.diff(traj.timestamps)[3:5])
    for k, seconds in zip((3, 4), since):
        np.testing.assert_allclose(rel[k][:3, 3], last * 0.5 ** (seconds / UNSUPPORTED_HALF_LIFE_S), atol=1e-6)
        # and its rotation where the pair has none (an unreadable frame's pairs): the last one's, decaying
        decay = 0.5 ** (seconds / UNSUPPORTED_HALF_LIFE_S)
        want = Rotation.from_rotvec(Rotation.from_matrix(rel[2][:3, :3]).as_rotvec() * decay)
        np.testing.assert_allclose(rel[k][:3, :3], want.as_matrix(), atol=1e-6)
    moved = sum(np.linalg.norm(rel[k][:3, 3]) for k in (3, 4))
    turned = sum(np.degrees(Rotation.from_matrix(rel[k][:3, :3]).magnitude()) for k in (3, 4))
    assert (
        f"2 flagged pair(s): the pose moved {moved:.3f} m and turned {turned:.2f}° over them "
        "(the last supported step, decaying)" in out
    )


# ------------------------------------------------------------------------------------------ export-model


def test_export_mode_unrelated_file_and_error_names(run_dir, tmp_path, capsys, monkeypatch):
    import errno
    import os

    import onnx

    notes = tmp_path / "notes.onnx"
    notes.write_text("my notes, not a model\n")
    rc = export_cli([str(run_dir), "--out", str(notes)])
    one_line_error(capsys, rc, "notes.onnx", "not a pairvo export", "--overwrite")
    assert notes.read_text() == "my notes, not a model\n"  # never replaced without --overwrite

    rc = export_cli([str(run_dir), "--out", str(run_dir / "model.pt")])  # the output would be the input
    one_line_error(capsys, rc, "one of the inputs")

    def disk_full(model, path, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(onnx, "save", disk_full)
    rc = export_cli([str(run_dir), "--out", str(tmp_path / "m.onnx")])
    line = one_line_error(capsys, rc, "m.onnx: No space left on device")
    assert ".tmp" not in line  # the file asked for, not the temporary one
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.onnx"]
    monkeypatch.undo()

    assert export_cli([str(run_dir), "--out", str(notes), "--overwrite"]) == 0
    umask = os.umask(0)
    os.umask(umask)
    assert notes.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600
