"""Bad input that used to degrade a result without a word (issue 24): each now gets a clear error
or a warning naming the file. A dangling image symlink, a truncated video, a missing
``$PAIRVO_CONFIGS`` folder, a dataset mixing presets, implausible trajectory values and NaN in
``--json``. (A damaged ``scene.json``: tests/readers/test_synthetic.py.)"""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from cli_assertions import one_line_error
from infer_helpers import INTRINSICS, write_frames, write_video

from pairvo import configs
from pairvo.core.errors import InputError
from pairvo.core.metrics import umeyama
from pairvo.core.trajectory_io import read_kitti_poses, read_timestamps, read_tum
from pairvo.features.preset import load_feature_preset
from pairvo.pipelines.evaluate_trajectory import cli as evaluate_trajectory_cli
from pairvo.pipelines.extraction.extract import extract_features
from pairvo.pipelines.extraction.presets import mix_after_extraction, refuse_mixed_presets
from pairvo.pipelines.extraction.sources import Source
from pairvo.pipelines.infer import cli as infer_cli
from pairvo.pipelines.readers import CameraIntrinsics, ImageFolderReader, VideoReader
from pairvo.pipelines.train_lstm import cli as train_cli


def camera(width: int, height: int) -> CameraIntrinsics:
    """Intrinsics of ``width``×``height`` frames (write_frames' focal length)."""
    return CameraIntrinsics(300.0, 300.0, width / 2, height / 2, width, height)


# ------------------------------------------------------------------------------ dangling symlinks


def test_a_dangling_image_symlink_stays_a_frame_reported_unreadable(tmp_path, caplog):
    folder = write_frames(tmp_path / "images", n=6)
    (folder / "000003.png").unlink()
    (folder / "000003.png").symlink_to(tmp_path / "gone.png")  # the frame's file was moved away
    with caplog.at_level(logging.WARNING, logger="pairvo.readers"):
        reader = ImageFolderReader(folder, camera(320, 240))
    # the frame keeps its place: dropping it would shift every later index (and times.txt rows)
    assert len(reader) == 6 and reader.image_paths[3].name == "000003.png"
    assert "000003.png: symlink to a missing file" in caplog.text and "gone.png" in caplog.text
    image, why, odd_size = reader.try_read_image(3)
    assert image is None and not odd_size and "000003.png" in why and "symlink to a missing file" in why
    assert reader.try_read_image(4)[0] is not None


def test_a_folder_of_dangling_symlinks_is_refused(tmp_path):
    folder = tmp_path / "images"
    folder.mkdir()
    for i in range(3):
        (folder / f"{i:06d}.png").symlink_to(tmp_path / f"gone{i}.png")
    with pytest.raises(InputError, match="every image is a symlink to a missing file"):
        ImageFolderReader(folder, camera(320, 240))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from infer_helpers import save_untrained

    return save_untrained(tmp_path_factory.mktemp("run") / "orb-run")


def test_vo_infer_reports_the_dangling_frame_by_name(run_dir, frames, tmp_path, capsys, caplog):
    folder = tmp_path / "images"
    shutil.copytree(frames, folder)
    (folder / "000004.png").unlink()
    (folder / "000004.png").symlink_to(tmp_path / "gone.png")
    out = tmp_path / "t.txt"
    rc = infer_cli(["--model", str(run_dir), "--input", str(folder), *INTRINSICS, "--out", str(out), "--no-progress"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "000004.png: symlink to a missing file" in caplog.text
    assert "4 (unreadable_frame)" in captured.out
    assert len(read_tum(out)) == 10  # one pose per frame, the dangling one included


# ------------------------------------------------------------------------------ truncated videos


def truncated_video(path: Path, frames: int = 51, keep: float = 0.55) -> Path:
    """An MJPG AVI of ``frames`` noise frames cut to ``keep`` of its bytes (27 of 51 decode)."""
    rng = np.random.default_rng(0)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    assert writer.isOpened()
    for _ in range(frames):
        writer.write(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    writer.release()
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    return path


def test_a_truncated_video_warns_with_both_frame_counts(tmp_path, caplog):
    video = truncated_video(tmp_path / "clip.avi")
    with caplog.at_level(logging.WARNING, logger="pairvo.readers"):
        reader = VideoReader(video, camera(64, 48))
    assert len(reader) == 27
    assert len(reader.notices) == 1
    for text in (caplog.text, reader.notices[0]):
        assert "clip.avi" in text and "ended early" in text and "lists 51 frames" in text and "first 27" in text


def test_a_whole_video_has_no_notice(tmp_path, frames):
    video = tmp_path / "v.avi"
    write_video(video, frames)
    assert VideoReader(video, camera(320, 240)).notices == ()


def test_vo_infer_ends_saying_the_video_ended_early(run_dir, frames, tmp_path, capsys, caplog):
    video = tmp_path / "v.avi"
    n = write_video(video, frames)
    data = video.read_bytes()
    video.write_bytes(data[: int(len(data) * 0.6)])
    out = tmp_path / "t.txt"
    rc = infer_cli(["--model", str(run_dir), "--input", str(video), *INTRINSICS, "--out", str(out), "--no-progress"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    last = captured.out.strip().splitlines()[-1]
    assert last.startswith("note: ") and "v.avi: the video ended early" in last and f"lists {n} frames" in last
    assert "ended early" in caplog.text  # said at the start as well
    assert len(read_tum(out)) < n
    record = json.loads((tmp_path / "t.txt.json").read_text())
    assert len(record["notices"]) == 1 and "v.avi: the video ended early" in record["notices"][0]


# ------------------------------------------------------------------------------ $PAIRVO_CONFIGS


def test_a_missing_configs_folder_is_refused_naming_the_variable(tmp_path, monkeypatch, capsys):
    missing = tmp_path / "my-configs"
    monkeypatch.setenv(configs.OVERRIDE_ENV, str(missing))
    with pytest.raises(InputError, match=r"\$PAIRVO_CONFIGS names this folder, which does not exist") as err:
        configs.config_path("extract", "sift")
    assert err.value.path == str(missing)
    (tmp_path / "file.yaml").write_text("x: 1\n")
    monkeypatch.setenv(configs.OVERRIDE_ENV, str(tmp_path / "file.yaml"))
    with pytest.raises(InputError, match="which is not a folder"):
        configs.names("extract")
    monkeypatch.setenv(configs.OVERRIDE_ENV, str(missing))
    rc = train_cli(["--scenario", "park", "--features", str(tmp_path), "--runs", str(tmp_path / "runs")])
    one_line_error(capsys, rc, "my-configs", "$PAIRVO_CONFIGS")


# ------------------------------------------------------------------------------ datasets of two presets


def two_preset_manifest() -> dict:
    sift, orb = load_feature_preset("sift")[0], load_feature_preset("orb")[0]
    seq = [("train-00", "train", "a"), ("val-00", "val", "b"), ("test-00", "test", "b")]
    return {
        "fingerprint": "b",
        "config": orb.to_dict(),
        "configs": {"a": {"config": sift.to_dict()}, "b": {"config": orb.to_dict()}},
        "sequences": [{"scenario": "park", "sequence": s, "split": sp, "fingerprint": fp} for s, sp, fp in seq],
    }


def test_a_mix_of_presets_is_refused_naming_sequences_and_presets(tmp_path):
    manifest = two_preset_manifest()
    with pytest.raises(InputError) as err:
        refuse_mixed_presets(manifest, tmp_path, ["park"], ["train", "val"], "training")
    msg = str(err.value)
    assert "_manifest.json" in msg and "training sequences" in msg
    assert "park/train-00 with preset 'sift'" in msg and "park/val-00 with preset 'orb'" in msg
    assert "re-extract" in msg and "--overwrite --preset" in msg
    refuse_mixed_presets(manifest, tmp_path, ["park"], ["val", "test"], "evaluated")  # one preset: fine
    # a renamed copy of a preset is the same preset (settings compared, not names)
    manifest["configs"]["a"]["config"] = {**manifest["configs"]["b"]["config"], "name": "my-orb"}
    refuse_mixed_presets(manifest, tmp_path, ["park"], ["train", "val"], "training")


def test_extracting_one_split_with_another_preset_warns_and_training_refuses(tiny_features, tmp_path, caplog, capsys):
    features = tmp_path / "features"
    shutil.copytree(tiny_features, features)
    val = next(p.parent for p in (tiny_features.parent / "synth").rglob("scene.json") if "val" in str(p))
    orb, chunk = load_feature_preset("orb")
    assert mix_after_extraction(json.loads((features / "_manifest.json").read_text()), features, orb, []) is not None
    with caplog.at_level(logging.WARNING, logger="pairvo.extract"):
        extract_features(orb, [Source(f"synthetic:{val}", "park")], features, chunk, overwrite=True, progress=False)
    warned = [r.getMessage() for r in caplog.records if "mixes presets" in r.getMessage()]
    assert len(warned) == 2  # before the work and at its end
    assert "preset 'orb'" in warned[0] and "with preset 'sift'" in warned[0] and "park/train-00" in warned[0]
    rc = train_cli(
        ["--scenario", "park", "--features", str(features), "--runs", str(tmp_path / "runs"), "--preset", "any"]
    )
    one_line_error(capsys, rc, "mix presets", "park/train-00 with preset 'sift'", "park/val-00 with preset 'orb'")
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_the_run_records_the_preset_of_its_own_sequences(tiny_features, tmp_path):
    from pairvo.pipelines.training.lstm import train_lstm
    from pairvo.pipelines.training.scenario import load_scenario_config

    features = tmp_path / "features"
    shutil.copytree(tiny_features, features)
    test = next(p.parent for p in (tiny_features.parent / "synth").rglob("scene.json") if "test" in str(p))
    orb, chunk = load_feature_preset("orb")
    extract_features(orb, [Source(f"synthetic:{test}", "park")], features, chunk, overwrite=True, progress=False)
    manifest = json.loads((features / "_manifest.json").read_text())
    assert manifest["config"]["name"] == "orb"  # the dataset's latest extraction: not the training one's
    conf = load_scenario_config("park").override(features=str(features), runs=str(tmp_path / "runs"))
    run = train_lstm(conf.override(train={"max_epochs": 1}), progress=False)
    from pairvo.models.train import load_model

    meta = load_model(run)[1]
    assert meta["feature_config"]["name"] == "sift"
    train_fp = next(e["fingerprint"] for e in manifest["sequences"] if e["split"] == "train")
    assert meta["features_fingerprint"] == train_fp != manifest["fingerprint"]


# ------------------------------------------------------------------------------ trajectories


def tum_rows(n: int = 12, x=lambda i: float(i)) -> list[str]:
    return [f"{i * 0.1:.6f} {x(i)} 0 0 0 0 0 1" for i in range(n)]


@pytest.mark.parametrize("value", ["1e308", "-3e9", "1e100"])
def test_implausible_positions_are_refused_at_load_with_the_line(tmp_path, value):
    rows = tum_rows()
    rows[4] = f"0.400000 {value} 0 0 0 0 0 1"
    (tmp_path / "t.txt").write_text("# header\n" + "\n".join(rows) + "\n")
    with pytest.raises(InputError, match=f"implausible value {value}.*positions are metres") as err:
        read_tum(tmp_path / "t.txt")
    assert err.value.line == 6
    kitti = "1 0 0 0 0 1 0 0 0 0 1 0\n" + f"1 0 0 {value} 0 1 0 0 0 0 1 0\n"
    (tmp_path / "k.txt").write_text(kitti)
    with pytest.raises(InputError, match="implausible value") as err:
        read_kitti_poses(tmp_path / "k.txt")
    assert err.value.line == 2


def test_plausible_large_coordinates_and_unix_times_load(tmp_path):
    # UTM northings (5.4e6 m) and Unix timestamps (1.7e9 s) are real trajectories
    rows = [f"{1.7e9 + i * 0.1:.6f} {5.4e6 + i} 4.5e5 0 0 0 0 1" for i in range(5)]
    (tmp_path / "utm.txt").write_text("\n".join(rows) + "\n")
    assert read_tum(tmp_path / "utm.txt").positions[0, 0] == 5.4e6


def test_nanosecond_timestamps_are_refused(tmp_path):
    (tmp_path / "times.txt").write_text("0\n1.7e18\n")
    with pytest.raises(InputError, match="timestamps are seconds") as err:
        read_timestamps(tmp_path / "times.txt")
    assert err.value.line == 2


def test_umeyama_refuses_positions_whose_squares_overflow():
    src = np.array([[0.0, 0, 0], [1e200, 0, 0], [0, 1e200, 0]])
    with pytest.raises(ValueError, match="too large to align"):
        umeyama(src, src, with_scale=True)


def test_json_never_holds_bare_nan_or_infinity(tmp_path, capsys):
    # a ground truth that does not move: drift (% of distance travelled) is not a number
    (tmp_path / "gt.txt").write_text("\n".join(tum_rows(x=lambda i: 0.0)) + "\n")
    (tmp_path / "est.txt").write_text("\n".join(tum_rows()) + "\n")
    rc = evaluate_trajectory_cli(
        ["--gt", str(tmp_path / "gt.txt"), "--est", str(tmp_path / "est.txt"), "--format", "tum", "--json"]
    )
    out = capsys.readouterr().out
    assert rc == 0

    def refuse(constant):
        raise AssertionError(f"bare {constant} in --json output")

    record = json.loads(out, parse_constant=refuse)
    assert record["drift_pct"] is None and "drift_pct" in record["non_finite"]


def test_every_json_record_is_json_without_bare_nan(caplog):
    """evaluate's metrics.json and vo-infer's run record go through the same writer as --json."""
    from pairvo.core.metrics import finite_json

    text = finite_json({"a": float("nan"), "b": {"c": float("inf"), "d": 1.5}, "e": [1.0, float("-inf")]})

    def refuse(constant):
        raise AssertionError(f"bare {constant} in the record")

    record = json.loads(text, parse_constant=refuse)
    assert record["a"] is None and record["b"] == {"c": None, "d": 1.5} and record["e"] == [1.0, None]
    assert record["non_finite"] == ["a", "b.c", "e[1]"] and "b.c" in caplog.text
    assert "non_finite" not in json.loads(finite_json({"x": 1.0}))


def test_a_1e308_trajectory_is_one_line_in_evaluate_trajectory(tmp_path, capsys):
    rows = tum_rows()
    rows[3] = "0.300000 1e308 1e308 0 0 0 0 1"
    (tmp_path / "gt.txt").write_text("\n".join(tum_rows()) + "\n")
    (tmp_path / "est.txt").write_text("\n".join(rows) + "\n")
    rc = evaluate_trajectory_cli(
        ["--gt", str(tmp_path / "gt.txt"), "--est", str(tmp_path / "est.txt"), "--format", "tum", "--align", "sim3"]
    )
    one_line_error(capsys, rc, "est.txt:4", "implausible value 1e308")
