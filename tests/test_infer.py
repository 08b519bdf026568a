"""vo-infer: streaming inference equals the offline path, survives bad frames, writes valid files."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from infer_helpers import INTRINSICS, folder_reader, save_untrained, write_video

from pairvo.core.errors import ConfigError, InputError
from pairvo.core.trajectory_io import read_kitti_poses, read_tum
from pairvo.features.pair_tables import read_manifest
from pairvo.features.preset import load_feature_preset
from pairvo.models.data import load_split
from pairvo.pipelines.extraction.extract import extract_features
from pairvo.pipelines.extraction.sources import Source
from pairvo.pipelines.infer import cli, infer


def test_session_pushes_give_the_poses_infer_writes(orb_run, frames, tmp_path):
    """The library session frame by frame, with no reader, output file or clock: the same poses."""
    from pairvo.models.session import VOModel, VOSession

    res = infer(orb_run, folder_reader(frames), tmp_path / "t.txt", progress=False)
    reader = folder_reader(frames)
    session = VOSession(VOModel.load(orb_run), reader.intrinsics.K)
    steps = [session.push(reader.read_image(i), float(t)) for i, t in enumerate(reader.timestamps)]
    assert steps[0].motion is None and steps[0].status is None and steps[1].status.value == "ok"
    np.testing.assert_array_equal(np.array([s.pose for s in steps]), res.poses)
    run = session.close()
    np.testing.assert_array_equal(run.motions, res.motions)
    assert run.status == res.status and run.n_poses == 10


def test_formats_round_trip_and_evo_reads_them(orb_run, frames, tmp_path):
    tum = infer(orb_run, folder_reader(frames), tmp_path / "t.txt", "tum", progress=False)
    kitti = infer(orb_run, folder_reader(frames), tmp_path / "k.txt", "kitti", progress=False)
    back = read_tum(tmp_path / "t.txt")
    np.testing.assert_allclose(back.poses, tum.poses, atol=1e-8)
    np.testing.assert_allclose(back.timestamps, np.arange(10) / 10.0, atol=1e-6)
    np.testing.assert_allclose(read_kitti_poses(tmp_path / "k.txt"), kitti.poses, atol=1e-8)
    np.testing.assert_array_equal(tum.poses, kitti.poses)  # deterministic
    evo = shutil.which("evo_traj", path=str(Path(sys.executable).parent)) or shutil.which("evo_traj")
    assert evo, "evo (a test dependency) is not installed"
    for fmt, name in (("tum", "t.txt"), ("kitti", "k.txt")):
        proc = subprocess.run([evo, fmt, str(tmp_path / name)], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr
        assert "10 poses" in proc.stdout, proc.stdout


def test_unreadable_frame_is_skipped_and_reported(orb_run, frames, tmp_path, caplog):
    folder = tmp_path / "images"
    shutil.copytree(frames, folder)
    (folder / "000004.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    caplog.set_level("WARNING", logger="pairvo")
    res = infer(orb_run, folder_reader(folder), tmp_path / "t.txt", "tum", progress=False)
    assert res.n_poses == 10  # the frame still has a pose: the model's state carries it
    assert [(i.index, i.kind) for i in res.issues] == [(4, "unreadable_frame")]
    assert res.status["unreadable_frame"] == 2  # pairs 3→4 and 4→5
    assert sum("000004.png" in r.getMessage() for r in caplog.records) == 1  # reported once
    assert len(read_tum(tmp_path / "t.txt")) == 10
    assert np.isfinite(res.poses).all()


def test_crash_leaves_the_poses_so_far(orb_run, frames, tmp_path):
    reader = folder_reader(frames)
    original = reader.read_image

    def failing(index):
        if index == 7:
            raise RuntimeError("camera unplugged")
        return original(index)

    reader.read_image = failing
    full = infer(orb_run, folder_reader(frames), tmp_path / "t.txt", "tum", progress=False)
    before = (tmp_path / "t.txt").read_bytes()
    with pytest.raises(RuntimeError, match="unplugged") as err:  # an interrupted rerun over a complete output
        infer(orb_run, reader, tmp_path / "t.txt", "tum", progress=False)
    assert (tmp_path / "t.txt").read_bytes() == before  # the earlier complete trajectory is kept
    partial = read_tum(tmp_path / "t.txt.partial")  # and the poses so far are beside it
    assert len(partial) == 7
    np.testing.assert_allclose(partial.poses, full.poses[:7], atol=1e-8)
    assert any("t.txt.partial" in n and "unchanged" in n for n in err.value.__notes__)


def test_truncated_video_ends_cleanly(orb_run, frames, tmp_path, capsys):
    video = tmp_path / "clip.avi"
    n = write_video(video, frames)
    data = video.read_bytes()
    video.write_bytes(data[: len(data) // 2])  # a recording cut off mid-file
    out = tmp_path / "t.txt"
    rc = cli(
        [
            "--model",
            str(orb_run),
            "--input",
            str(video),
            *INTRINSICS,
            "--out",
            str(out),
            "--format",
            "tum",
            "--no-progress",
        ]
    )
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    poses = read_tum(out)
    assert 2 <= len(poses) < n
    assert f"{len(poses)} poses" in captured.out and "frames/s" in captured.out


def test_video_without_calibration_says_which_flags(orb_run, frames, tmp_path, capsys):
    video = tmp_path / "clip.avi"
    write_video(video, frames)
    rc = cli(["--model", str(orb_run), "--input", str(video), "--out", str(tmp_path / "t.txt")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert "--calib" in err and "--fx --fy --cx --cy" in err
    assert not (tmp_path / "t.txt").exists()


def test_model_and_preset_mismatches_are_refused(orb_run, tmp_path, frames):
    with pytest.raises(ConfigError, match="not the one the model was trained on"):
        infer(orb_run, folder_reader(frames), tmp_path / "t.txt", preset="sift")
    with pytest.raises(ConfigError, match="export-model"):
        infer(orb_run, folder_reader(frames), tmp_path / "t.txt", backend="onnx")
    with pytest.raises(InputError, match="does not exist"):
        infer(tmp_path / "nothing", folder_reader(frames), tmp_path / "t.txt")
    # a model without a stored preset: found by its features fingerprint among configs/extract/
    legacy = tmp_path / "legacy"
    shutil.copytree(orb_run, legacy)
    blob = torch.load(legacy / "model.pt", weights_only=False)
    del blob["feature_config"]
    torch.save(blob, legacy / "model.pt")
    assert infer(legacy, folder_reader(frames), tmp_path / "t.txt", max_frames=3, progress=False).preset == "orb"
    blob["features_fingerprint"] = "0" * 16
    torch.save(blob, legacy / "model.pt")
    with pytest.raises(ConfigError, match="pass --preset"):
        infer(legacy, folder_reader(frames), tmp_path / "t.txt")


@pytest.mark.shared_data
def test_kitti_clip_as_image_folder_matches_offline_evaluate(shared_data, tmp_path, capsys):
    """Done-when of issue 7: the plain image folder streamed = extract-features + evaluate offline."""
    from pairvo.core.evaluation import evaluate_poses
    from pairvo.core.metrics import Alignment
    from pairvo.pipelines.evaluate import evaluate_model

    clip = shared_data / "kitti" / "06-clip"
    conf, chunk = load_feature_preset("orb")
    features = extract_features(
        conf, [Source(f"kitti:{clip}", "kitti", "test")], tmp_path / "features", chunk, workers=1, progress=False
    )
    manifest = read_manifest(features)
    seqs = load_split(features, ["kitti"], "test", 64)
    run = save_untrained(tmp_path / "run", norm_from=seqs, fingerprint=manifest["fingerprint"])
    report = evaluate_model(run, features, "test", out_dir=tmp_path / "eval")
    offline = report.sequences[0]

    out = tmp_path / "traj.txt"
    rc = cli(
        [
            "--model",
            str(run),
            "--input",
            str(clip / "image_0"),
            "--calib",
            str(clip / "calib.txt"),
            "--out",
            str(out),
            "--format",
            "kitti",
            "--no-progress",
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0
    for stage in ("decode", "detect", "match", "PSC-RANSAC", "LSTM", "frames/s"):
        assert stage in text
    est = read_kitti_poses(out)
    assert len(est) == 51
    gt = read_kitti_poses(offline.files["gt_kitti"])
    streamed = evaluate_poses(gt, est, Alignment.SE3, seqs[0].timestamps)
    assert abs(streamed.ate.rmse - offline.metrics.ate.rmse) <= 1e-6
    assert abs(streamed.drift_pct - offline.metrics.drift_pct) <= 1e-6
    # float32 kernels differ by batch shape in the last bit; the trajectories agree far below a millimetre
    np.testing.assert_allclose(est, read_kitti_poses(offline.files["est_kitti"]), atol=1e-5)
