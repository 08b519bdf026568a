"""Issue 24: options that ended in a traceback or a misleading message. ``train-lstm --net`` /
``--trainer`` items are checked as config files are; ``evaluate-trajectory --plot plot.xyz`` is
refused before the run; a huge ``--max-diff`` pairs no pose twice (the old message blamed the
timestamps); ``evaluate`` takes a dataset extracted with the model's own preset whatever its chunk
size; export-model's log names ``--overwrite``."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from infer_helpers import FX, save_untrained, write_frames

from pairvo.core.trajectory_io import Trajectory
from pairvo.pipelines.evaluate_trajectory import associate_trajectories
from pairvo.pipelines.evaluate_trajectory import cli as evaluate_trajectory
from pairvo.pipelines.train_lstm import cli as train_lstm

TUM_DATA = ("trajectories/freiburg1_xyz-groundtruth.txt", "trajectories/freiburg1_xyz-ORB_kf_mono.txt")


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--net", "lstm_hidden=-5"], "--net lstm_hidden=-5: net.lstm_hidden must be >= 1, got -5"),
        (["--net", "lstm_hidden=abc"], "--net lstm_hidden=abc: net.lstm_hidden must be an integer, got 'abc'"),
        (["--net", "dropout=1.5"], "--net dropout=1.5: net.dropout must be in [0, 1), got 1.5"),
        (["--net", "bogus_key=3"], "--net bogus_key=3: unknown key 'bogus_key' in net; expected one of"),
        (["--net", "lstm_hiden=96"], "unknown key 'lstm_hiden' in net (did you mean 'lstm_hidden'?)"),
        (["--net", "pair_dim=4"], "--net pair_dim=4: net.pair_dim is set from the feature dataset's columns"),
        (["--net", "rot_valid_idx=99"], "rot_valid_idx must be a pair column index in 0.."),
        (["--trainer", "bogus=1"], "--trainer bogus=1: unknown Lightning Trainer argument 'bogus'"),
        (["--trainer", "precison=16"], "unknown Lightning Trainer argument 'precison' (did you mean 'precision'?)"),
        (
            ["--trainer", "max_epochs=3"],
            "--trainer max_epochs=3: trainer 'max_epochs' is set by train-lstm: use --epochs",
        ),
    ],
)
def test_train_lstm_overrides_are_checked_like_config_files(tmp_path, capsys, argv, needle):
    rc = train_lstm(["--scenario", "park", *argv, "--features", str(tmp_path / "none"), "--runs", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("train-lstm: error: ") and needle in err, err


@pytest.mark.parametrize(
    "section, needle",
    [
        ("net: {lstm_hidden: -5}", "net.lstm_hidden must be >= 1, got -5"),
        ("net: {lstm_hiden: 96}", "unknown key 'lstm_hiden' in net (did you mean 'lstm_hidden'?)"),
        ("trainer: {bogus: 1}", "unknown Lightning Trainer argument 'bogus'"),
    ],
)
def test_a_scenario_files_net_and_trainer_sections_are_checked_with_the_line(tmp_path, capsys, section, needle):
    from pairvo.configs import config_path

    text = config_path("scenarios", "park").read_text()
    key = section.split(":")[0]
    lines = [section if line.startswith(f"{key}:") else line for line in text.splitlines()]
    assert section in lines
    path = tmp_path / "park.yaml"
    path.write_text("\n".join(lines) + "\n")
    rc = train_lstm(["--scenario", str(path), "--features", str(tmp_path / "none"), "--runs", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and f"{path}:{lines.index(section) + 1}: " in err and needle in err, err


def test_an_unknown_plot_format_is_refused_before_the_run(shared_data, tmp_path, capsys):
    gt, est = (str(shared_data / p) for p in TUM_DATA)
    rc = evaluate_trajectory(["--gt", gt, "--est", est, "--format", "tum", "--plot", str(tmp_path / "plot.xyz")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "matplotlib cannot write 'xyz' images; name it with one of: " in err and ".png" in err and ".svg" in err
    assert not list(tmp_path.iterdir())


def _tum(stamps) -> Trajectory:
    stamps = np.asarray(stamps, float)
    poses = np.repeat(np.eye(4)[None], len(stamps), 0)
    poses[:, 0, 3] = np.arange(len(stamps))
    return Trajectory(poses, stamps)


def test_a_huge_max_diff_pairs_each_pose_once(caplog):
    gt = _tum(np.arange(10) * 0.1)  # 0.0 … 0.9 s
    est = _tum(0.5 + np.arange(10) * 0.1)  # 0.5 … 1.4 s: the last five are past the ground truth
    with caplog.at_level(logging.WARNING, logger="pairvo.evaluate"):
        g, e = associate_trajectories(gt, est, max_diff=1e9)
    assert np.all(np.diff(g.timestamps) > 0) and np.all(np.diff(e.timestamps) > 0)  # no pose used twice
    assert len(g) == 5 and np.allclose(g.timestamps, e.timestamps)
    assert "each pose is paired once" in caplog.text


def test_a_huge_max_diff_does_not_blame_the_timestamps(shared_data, tmp_path, capsys):
    gt, est = (shared_data / p for p in TUM_DATA)
    rows = np.loadtxt(est)
    rows[:, 0] += 30.0  # after the ground truth's last stamp: another clock, say
    late = tmp_path / "late.txt"
    np.savetxt(late, rows, fmt="%.9f")
    rc = evaluate_trajectory(["--gt", str(gt), "--est", str(late), "--format", "tum", "--max-diff", "1e9"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert rc == 2 and "strictly increasing" not in err and "is --max-diff too small" not in err, err
    assert "need at least 2: the two do not overlap in time" in err, err


def test_evaluate_takes_features_of_the_models_own_preset_at_another_chunk_size(tmp_path):
    from pairvo.features.preset import load_feature_preset
    from pairvo.pipelines.evaluate import evaluate_model
    from pairvo.pipelines.extraction.extract import extract_features
    from pairvo.pipelines.extraction.sources import Source

    frames = write_frames(tmp_path / "seq", 6)
    poses = tmp_path / "poses.txt"
    poses.write_text("".join(f"1 0 0 {0.04 * i} 0 1 0 0 0 0 1 {0.25 * i}\n" for i in range(6)))
    seq = Source(
        f"folder:{frames}", "park", "test", {"fx": FX, "fy": FX, "cx": 160.0, "cy": 120.0, "poses": str(poses)}
    )
    run = save_untrained(tmp_path / "run", preset="sift")  # trained (as it says) on sift at its chunk size
    conf, chunk = load_feature_preset("sift")
    assert chunk != 3
    ds = extract_features(conf, [seq], tmp_path / "ds", 3, progress=False)
    report = evaluate_model(run, ds, scenarios=["park"], out_dir=tmp_path / "eval")
    assert report.split == "test" and (tmp_path / "eval" / "metrics.json").is_file()
    other = save_untrained(tmp_path / "orb-run", preset="orb")  # another preset's model is still refused
    with pytest.raises(Exception, match="it was trained on 'orb' features .*, sequence park/seq holds 'sift'"):
        evaluate_model(other, ds, scenarios=["park"], out_dir=tmp_path / "eval2")


def test_export_model_names_the_option_not_the_argument(orb_run, tmp_path, caplog):
    from pairvo.pipelines.export_model import cli as export_model

    out = tmp_path / "m.onnx"
    assert export_model([str(orb_run), "--out", str(out)]) == 0
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="pairvo"):
        assert export_model([str(orb_run), "--out", str(out)]) == 0  # already this model's export: kept
    assert "kept (export-model --overwrite redoes it" in caplog.text
    assert Path(out).is_file()
