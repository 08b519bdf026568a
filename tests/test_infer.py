"""vo-infer: streaming inference equals the offline path, survives bad frames, writes valid files."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from core.errors import ConfigError, InputError
from core.trajectory_io import read_kitti_poses, read_tum
from features.dataset import read_manifest
from features.preset import load_preset
from models.data import PAIR_FEATURES, TOKEN_FEATURES, feature_spec, load_split
from models.export import export_onnx
from models.net import MotionNet, MotionNetConfig
from models.train import save_model
from models.windows import normalization_stats
from pipelines.dataset.extract import extract_features
from pipelines.dataset.sources import Source
from pipelines.infer import cli, infer
from pipelines.readers import open_input

ROOT = Path(__file__).resolve().parents[1]
FX, FY, CX, CY = 300.0, 300.0, 160.0, 120.0


def save_untrained(
    run_dir: Path, preset: str = "orb", norm_from=None, fingerprint: str | None = None, camera: dict | None = None
) -> Path:
    """An untrained MotionNet as a run folder whose metadata names ``preset`` (what train-lstm writes)."""
    conf, chunk = load_preset(preset)
    torch.manual_seed(0)
    net = MotionNet(MotionNetConfig(token_dim=len(TOKEN_FEATURES), pair_dim=len(PAIR_FEATURES))).eval()
    if norm_from is not None:  # as fit() does: statistics of the data the model sees
        net.set_normalization(**normalization_stats(norm_from))
    run_dir.mkdir(parents=True, exist_ok=True)
    save_model(
        run_dir / "model.pt",
        net,
        {
            "feature_spec": feature_spec(64, camera),
            "train_scenarios": ["kitti"],
            "feature_config": conf.to_dict(),
            "features_fingerprint": fingerprint or conf.fingerprint(chunk_frames=chunk),
        },
    )
    return run_dir


def write_frames(folder: Path, n: int = 10) -> Path:
    """``n`` 320×240 PNGs of a camera moving forward and right past two textured planes at 6 m
    and 14 m (real parallax, so PSC-RANSAC finds the motion), intrinsics FX FY CX CY."""
    rng = np.random.default_rng(0)
    texture = cv2.GaussianBlur((rng.random((1200, 1200)) * 255).astype(np.float32), (0, 0), 2.0)
    texture = cv2.normalize(texture, None, 0, 255, cv2.NORM_MINMAX)
    v, u = np.mgrid[0:240, 0:320].astype(np.float32)
    near = u < 160 + 40 * np.sin(v / 40)
    depth = np.where(near, 6.0, 14.0)
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cz, cx = 0.25 * i, 0.04 * i  # camera centre after i frames (m)
        X = (u - CX) * (depth - cz) / FX + cx  # where each pixel's ray meets its plane
        Y = (v - CY) * (depth - cz) / FY
        mx = (X * 60 + 400 + np.where(near, 0, 300)).astype(np.float32)  # 60 texture px per metre
        my = (Y * 60 + 600).astype(np.float32)
        cv2.imwrite(str(folder / f"{i:06d}.png"), cv2.remap(texture, mx, my, cv2.INTER_LINEAR).astype(np.uint8))
    return folder


@pytest.fixture(scope="module")
def orb_run(tmp_path_factory) -> Path:
    return save_untrained(tmp_path_factory.mktemp("run") / "orb-run")


@pytest.fixture(scope="module")
def orb_onnx(orb_run, tmp_path_factory) -> Path:
    return export_onnx(orb_run, tmp_path_factory.mktemp("onnx") / "model.onnx")


@pytest.fixture(scope="module")
def frames(tmp_path_factory) -> Path:
    return write_frames(tmp_path_factory.mktemp("frames") / "images")


def folder_reader(path: Path):
    return open_input(path, fx=FX, fy=FY, cx=CX, cy=CY)


def test_torch_and_onnx_backends_agree(orb_run, orb_onnx, frames, tmp_path):
    a = infer(orb_run, folder_reader(frames), tmp_path / "torch.txt", "tum", progress=False)
    b = infer(orb_onnx, folder_reader(frames), tmp_path / "onnx.txt", "tum", progress=False)
    assert (a.backend.value, b.backend.value) == ("torch", "onnx")
    assert a.n_poses == b.n_poses == 10 and a.status == b.status
    assert a.status == {"ok": 9}  # the synthetic frames really match
    np.testing.assert_allclose(b.motions, a.motions, atol=1e-5)
    np.testing.assert_allclose(b.poses, a.poses, atol=1e-5)
    assert not a.issues


def test_session_pushes_give_the_poses_infer_writes(orb_run, frames, tmp_path):
    """The library session frame by frame, with no reader, output file or clock: the same poses."""
    from models.session import VOModel, VOSession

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


def _write_video(path: Path, frames: Path) -> int:
    images = sorted(frames.glob("*.png"))
    first = cv2.imread(str(images[0]))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, first.shape[1::-1])
    assert writer.isOpened()
    for p in images:
        writer.write(cv2.imread(str(p)))
    writer.release()
    return len(images)


def test_truncated_video_ends_cleanly(orb_run, frames, tmp_path, capsys):
    video = tmp_path / "clip.avi"
    n = _write_video(video, frames)
    data = video.read_bytes()
    video.write_bytes(data[: len(data) // 2])  # a recording cut off mid-file
    out = tmp_path / "t.txt"
    rc = cli(
        [
            "--model",
            str(orb_run),
            "--input",
            str(video),
            "--fx",
            str(FX),
            "--fy",
            str(FY),
            "--cx",
            str(CX),
            "--cy",
            str(CY),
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
    _write_video(video, frames)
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
    from core.evaluation import evaluate_poses
    from core.metrics import Alignment
    from pipelines.evaluate import evaluate_model

    clip = shared_data / "kitti" / "06-clip"
    conf, chunk = load_preset("orb")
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


ONNX_ONLY = r"""
import sys, json
sys.path.insert(0, sys.argv[1])
from models.onnx_runtime import OnnxMotionModel
import numpy as np
m = OnnxMotionModel(sys.argv[2])
spec = m.feature_spec
n, ft, fp = spec["tokens_per_pair"], len(spec["token_features"]), len(spec["pair_features"])
motion, state = m.step(np.zeros((n, ft), np.float32), np.zeros(n, bool), np.zeros(fp, np.float32))
print(json.dumps({"torch": "torch" in sys.modules, "lightning": "lightning" in sys.modules,
                  "finite": bool(np.isfinite(motion).all())}))
"""


def test_onnx_runner_needs_no_torch(orb_onnx):
    proc = subprocess.run(
        [sys.executable, "-c", ONNX_ONLY, str(ROOT), str(orb_onnx)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == {"torch": False, "lightning": False, "finite": True}


ONNX_PIPELINE = r"""
import sys, json
sys.path.insert(0, sys.argv[1])
from pipelines.infer import infer
from pipelines.readers import open_input
res = infer(sys.argv[2], open_input(sys.argv[3], fx=300, fy=300, cx=160, cy=120), sys.argv[4], progress=False)
print(json.dumps({"torch": "torch" in sys.modules, "lightning": "lightning" in sys.modules, "poses": res.n_poses}))
"""


def test_onnx_backend_pipeline_needs_no_torch(orb_onnx, frames, tmp_path):
    """The whole vo-infer --backend onnx run, in a fresh interpreter: torch is never imported."""
    proc = subprocess.run(
        [sys.executable, "-c", ONNX_PIPELINE, str(ROOT), str(orb_onnx), str(frames), str(tmp_path / "t.txt")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == {"torch": False, "lightning": False, "poses": 10}


def test_scale_resizes_frames_and_intrinsics(orb_run, frames, tmp_path, capsys):
    from pipelines.readers import ResizedReader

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
                "--fx",
                str(FX),
                "--fy",
                str(FY),
                "--cx",
                str(CX),
                "--cy",
                str(CY),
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
                "--fx",
                str(FX),
                "--fy",
                str(FY),
                "--cx",
                str(CX),
                "--cy",
                str(CY),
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
    base = infer(orb_run, folder_reader(frames), tmp_path / "h1.txt", "kitti", camera_height=1.3)
    double = infer(orb_run, folder_reader(frames), tmp_path / "h2.txt", "kitti", camera_height=2.6)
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
        "--fx",
        str(FX),
        "--fy",
        str(FY),
        "--cx",
        str(CX),
        "--cy",
        str(CY),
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
    from models.session import resize_factor

    assert resize_factor(613, 620) == 1.0  # within 5 %: the model is focal-length normalised
    assert resize_factor(1226, 620) == 0.5  # 613 px: an exact box filter, within 5 % of 620
    assert resize_factor(1920, 620) == pytest.approx(1 / 3)
    assert resize_factor(1000, 620) == pytest.approx(0.62)  # no 1/k lands near: the plain ratio
    assert resize_factor(300, 620) == pytest.approx(620 / 300)
