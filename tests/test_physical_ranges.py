"""Numbers outside their physical range (issue 24): camera heights, the principal point, the
automatic upscale, thread counts, and a model whose motion is not finite. Each is refused with one
line naming what gave it, and no NaN pose is ever written. A source that records its camera height
(a rendered sequence's scene.json) supplies it."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from cli_assertions import one_line_error, parse_error
from infer_helpers import CX, CY, FX, FY, INTRINSICS, folder_reader, save_untrained

from pairvo.core.errors import InputError
from pairvo.core.limits import MAX_THREADS, check_camera_height, max_threads
from pairvo.core.trajectory_io import read_tum
from pairvo.models.session import VOModel, VOSession
from pairvo.pipelines.evaluate import cli as evaluate_cli
from pairvo.pipelines.evaluate import warn_recorded_heights
from pairvo.pipelines.infer import cli, infer
from pairvo.pipelines.scenario_report import cli as report_cli

ROOT = Path(__file__).resolve().parents[1]


def kitti_layout(frames: Path, seq: Path, cx: float = CX, scene: dict | None = None) -> Path:
    """``frames`` as a KITTI sequence folder (with ``scene.json``: a rendered one, ``synthetic:``)."""
    shutil.copytree(frames, seq / "image_0")
    (seq / "calib.txt").write_text(f"P0: {FX} 0 {cx} 0 0 {FY} {CY} 0 0 0 1 0\n")
    (seq / "times.txt").write_text("".join(f"{0.1 * i}\n" for i in range(len(list(frames.glob("*.png"))))))
    if scene is not None:
        (seq / "scene.json").write_text(json.dumps(scene))
    return seq


# ------------------------------------------------------------------------------------------ camera height


@pytest.mark.parametrize("height", ["1e308", "1e9", "1e-9", "0.01", "51", "nan", "-1"])
def test_implausible_camera_heights_are_refused_by_every_command(height, orb_run, frames, tmp_path, capsys):
    """Landed code: 1e308 passed "finite > 0" and wrote NaN poses with exit 0."""
    out = tmp_path / "t.txt"
    args = ["--model", str(orb_run), "--input", str(frames), *INTRINSICS, "--out", str(out)]
    rc = cli([*args, "--camera-height", height])
    parse_error(capsys, rc, "--camera-height", "finite" if height == "nan" else "0.05–50 m")
    assert not out.exists() and not out.with_name("t.txt.partial").exists()
    rc = evaluate_cli([str(orb_run), "--features", str(tmp_path), "--camera-height", height])
    parse_error(capsys, rc, "--camera-height", "finite" if height == "nan" else "0.05–50 m")
    rc = report_cli(["--out", str(tmp_path / "rep"), "--camera-height", height])
    parse_error(capsys, rc, "--camera-height", "finite" if height == "nan" else "0.05–50 m")


def test_the_camera_height_limits_are_in_the_help_and_the_ends_are_accepted(capsys):
    for command in (cli, evaluate_cli, report_cli):
        assert command(["--help"]) == 0
        assert "0.05–50 m" in capsys.readouterr().out.replace("\n", " ")
    assert check_camera_height("0.05") == 0.05 and check_camera_height(50) == 50.0


def test_the_library_refuses_them_too(orb_run, frames, tmp_path):
    vo = VOModel.load(orb_run)
    K = folder_reader(frames).intrinsics.K
    for bad in (1e308, 1e-9, float("nan"), float("inf")):
        with pytest.raises(InputError, match="0.05–50 m"):
            VOSession(vo, K, bad)
        with pytest.raises(InputError, match="0.05–50 m"):
            infer(orb_run, folder_reader(frames), tmp_path / "t.txt", camera_height_m=bad, progress=False)
    assert not (tmp_path / "t.txt").exists()


def test_config_files_refuse_them_with_file_and_line(tmp_path):
    from pairvo.core.errors import ConfigError
    from pairvo.pipelines.report.config import load_report_config
    from pairvo.pipelines.synth.presets import synth_config
    from pairvo.pipelines.training.scenario import load_scenario_config

    text = (ROOT / "configs" / "scenarios" / "park.yaml").read_text()
    (tmp_path / "s.yaml").write_text(re.sub(r"camera_height_m: 1\.65", "camera_height_m: 1.0e+9", text))
    with pytest.raises(ConfigError, match=r"s\.yaml:\d+: .*camera_height_m must be 0.05–50 m"):
        load_scenario_config(tmp_path / "s.yaml")
    text = (ROOT / "configs" / "report.yaml").read_text()
    (tmp_path / "r.yaml").write_text(re.sub(r"camera_height_m: 1\.65", "camera_height_m: 1.0e-9", text))
    with pytest.raises(ConfigError, match=r"r\.yaml:\d+: .*real.camera_height_m must be 0.05–50 m"):
        load_report_config(tmp_path / "r.yaml")
    with pytest.raises(ConfigError, match="camera.height_m must be 0.05–50 m"):
        synth_config({"camera": {"height_m": 100}}, "park")
    with pytest.raises(ConfigError, match=r"camera.height_m_range\[0\] must be 0.05–50 m"):
        synth_config({"camera": {"height_m_range": [0.01, 2.0]}}, "park")


# ------------------------------------------------------------------------------------------ the source's height


@pytest.mark.slow  # renders
def test_a_rendered_sequence_supplies_its_recorded_camera_height(orb_run, frames, tmp_path, caplog):
    """Landed code: scene.json's 1.297 m was ignored for the default 1.65 m (a 27 % longer path)."""
    scene = {"camera_mount": {"height_m": 1.297, "pitch_deg": 0.0, "roll_deg": 0.0}}
    rendered = kitti_layout(frames, tmp_path / "rendered", scene=scene)
    plain = kitti_layout(frames, tmp_path / "plain")
    with caplog.at_level("INFO", logger="pairvo"):
        own = infer(orb_run, f"synthetic:{rendered}", tmp_path / "own.txt", progress=False)
    assert "camera height 1.297 m (recorded by the source)" in caplog.text
    assert (own.camera_height_m, own.camera_height_from) == (1.297, "source")
    record = json.loads((tmp_path / "own.txt.json").read_text())
    assert (record["camera_height_m"], record["camera_height_from"]) == (1.297, "source")
    same = infer(orb_run, f"kitti:{plain}", tmp_path / "same.txt", camera_height_m=1.297, progress=False)
    np.testing.assert_array_equal(own.poses, same.poses)
    assert same.camera_height_from == "option"
    default = infer(orb_run, f"kitti:{plain}", tmp_path / "default.txt", progress=False)
    assert (default.camera_height_m, default.camera_height_from) == (1.65, "default")

    caplog.clear()
    with caplog.at_level("WARNING", logger="pairvo"):
        forced = infer(orb_run, f"synthetic:{rendered}", tmp_path / "forced.txt", camera_height_m=1.65, progress=False)
    assert "camera height 1.65 m (--camera-height) differs from the 1.297 m" in caplog.text
    assert (forced.camera_height_m, forced.camera_height_from) == (1.65, "option")


def test_an_implausible_recorded_height_is_refused_naming_the_source(orb_run, frames, tmp_path, capsys):
    rendered = kitti_layout(frames, tmp_path / "rendered", scene={"camera_mount": {"height_m": 1e308}})
    rc = cli(["--model", str(orb_run), "--input", f"synthetic:{rendered}", "--out", str(tmp_path / "t.txt")])
    one_line_error(capsys, rc, str(rendered), "recorded camera height must be 0.05–50 m")


def test_evaluate_warns_when_the_option_differs_from_a_recorded_height(caplog):
    class Seq:  # what warn_recorded_heights reads of a SequenceTensors
        def __init__(self, name, heights):
            self.name, self.heights = name, np.asarray(heights, float)

        def height_scale(self):
            return self.heights[:, None]

    with caplog.at_level("WARNING", logger="pairvo"):
        warn_recorded_heights([Seq("park/test-00", [1.297] * 3), Seq("kitti/06", [1.65] * 3)], 1.65)
    assert "park/test-00 records its own camera height (1.297 m)" in caplog.text
    assert "kitti/06" not in caplog.text


# ------------------------------------------------------------------------------------------ intrinsics, sizes, threads


def test_a_principal_point_off_the_image_is_refused_naming_what_gave_it(orb_run, frames, tmp_path, capsys):
    out = tmp_path / "t.txt"
    base = ["--model", str(orb_run), "--input", str(frames), "--out", str(out), "--no-progress"]
    rc = cli([*base, "--fx", str(FX), "--fy", str(FY), "--cx", "400", "--cy", str(CY)])  # frames are 320 wide
    one_line_error(capsys, rc, "--cx/--cy", "principal point cx=400", "[0, 320]")
    calib = tmp_path / "calib.txt"
    calib.write_text(f"{FX} {FY} {CX} -3\n")
    rc = cli([*base, "--calib", str(calib)])
    one_line_error(capsys, rc, str(calib), "cy=-3", "[0, 240]")
    seq = kitti_layout(frames, tmp_path / "seq", cx=1000.0)
    rc = cli(["--model", str(orb_run), "--input", f"kitti:{seq}", "--out", str(out)])
    one_line_error(capsys, rc, str(seq), "its calibration", "cx=1000")
    assert not out.exists()


def test_frames_too_small_for_the_model_are_refused(frames, tmp_path, capsys):
    """Landed code: 10x10 frames were upscaled 62x to a 620-px model while --scale above 4 is refused."""
    run = save_untrained(
        tmp_path / "run", camera={"fx": 359.0, "fy": 359.0, "cx": 303.0, "cy": 92.0, "width": 620, "height": 188}
    )
    tiny = tmp_path / "tiny"
    tiny.mkdir()
    for i, png in enumerate(sorted(frames.glob("*.png"))[:3]):
        cv2.imwrite(str(tiny / f"{i:06d}.png"), cv2.resize(cv2.imread(str(png), cv2.IMREAD_GRAYSCALE), (10, 10)))
    rc = cli(["--model", str(run), "--input", str(tiny), "--fx", "9", "--fy", "9", "--cx", "5", "--cy", "5",
              "--out", str(tmp_path / "t.txt")])  # fmt: skip
    one_line_error(capsys, rc, str(tiny), "10x10 px, too small for this model", "620 px wide", "62.0x", "155 px")


def test_thread_counts_are_capped(orb_run, frames, tmp_path, capsys):
    """Landed code: --threads 100000 died in libgomp ("Out of memory")."""
    out = tmp_path / "t.txt"
    rc = cli(["--model", str(orb_run), "--input", str(frames), *INTRINSICS, "--out", str(out), "--threads", "100000"])
    parse_error(capsys, rc, "--threads", f"expected at most {max_threads()} threads")
    assert 1 <= max_threads() <= MAX_THREADS
    assert cli(["--help"]) == 0 and f"1 to {max_threads()}" in capsys.readouterr().out


@pytest.mark.parametrize("command", ["extract-features", "synthesize"])
def test_worker_counts_are_capped(command, tmp_path, capsys):
    """Landed code: --workers had no upper bound (100000 processes would be started)."""
    from pairvo.pipelines.extract_features import cli as extract_cli
    from pairvo.pipelines.synthesize import cli as synthesize_cli

    run = extract_cli if command == "extract-features" else synthesize_cli
    rc = run(["--workers", "100000", "--out", str(tmp_path / "out"), "--scenario", "park"])
    parse_error(capsys, rc, "--workers", f"expected at most {max_threads()} worker processes")
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------------------ non-finite poses


def test_a_model_giving_nan_stops_before_any_nan_pose_is_written(orb_run, frames, tmp_path, capsys, monkeypatch):
    """A damaged model's NaN motion: one line naming the model and the pair, exit 2, only finite poses kept."""
    from pairvo.models.stepper import TorchStepper

    real_step = TorchStepper.step
    calls = {"n": 0}

    def step(self, tokens, mask, pairs):
        calls["n"] += 1
        motion = real_step(self, tokens, mask, pairs)
        return motion * np.nan if calls["n"] == 4 else motion

    monkeypatch.setattr(TorchStepper, "step", step)
    out = tmp_path / "t.txt"
    rc = cli(["--model", str(orb_run), "--input", str(frames), *INTRINSICS, "--out", str(out), "--no-progress"])
    one_line_error(capsys, rc, str(orb_run), "non-finite motion", "pair 3→4", "t.txt.partial")
    assert not out.exists()
    kept = read_tum(out.with_name("t.txt.partial"))
    assert len(kept.poses) == 4 and np.isfinite(kept.poses).all()
