"""train-lstm and evaluate on a tiny feature dataset made here (renderer → extract-features)."""

import json

import numpy as np
import pytest

from pairvo.core.errors import ConfigError, InputError
from pairvo.models.data import load_split
from pairvo.pipelines.evaluate import cli as evaluate_cli
from pairvo.pipelines.evaluate import evaluate_model
from pairvo.pipelines.train_lstm import cli
from pairvo.pipelines.training.lstm import train_lstm
from pairvo.pipelines.training.scenario import load_scenario_config


def test_all_scenario_configs_load():
    for name in ["open_road", "park", "night", "all"]:
        conf = load_scenario_config(name)
        assert conf.scenario == name and conf.train.lr == 0.003
    assert list(load_scenario_config("all").train_scenarios) == ["open_road", "park", "night"]


def test_unknown_scenario_is_one_line(capsys):
    assert cli(["--scenario", "moon"]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'moon'" in err and "Traceback" not in err
    with pytest.raises(ConfigError):
        load_scenario_config("moon")


def test_train_reuse_and_evaluate(tiny_features, tmp_path, capsys):
    runs = tmp_path / "runs"
    # --threshold 0: on the tiny set the geometry head can reach the paper's threshold in one
    # epoch; here the max-epoch guard is the path under test (the threshold rule: tests/models)
    args = [
        "--scenario",
        "park",
        "--features",
        str(tiny_features),
        "--runs",
        str(runs),
        "--epochs",
        "2",
        "--threshold",
        "0",
        "--no-progress",
    ]
    assert cli(args) == 0
    out = capsys.readouterr().out
    assert "stopped by max_epochs after 2 epochs" in out
    run_dirs = [p for p in runs.iterdir() if not p.name.startswith(".")]
    assert len(run_dirs) == 1 and run_dirs[0].name.startswith("park-")
    summary = json.loads((run_dirs[0] / "summary.json").read_text())
    assert summary["parameters"] <= 300_000 and summary["train_sequences"] == ["park/train-00"]
    mtime = (run_dirs[0] / "model.pt").stat().st_mtime_ns
    assert cli(args) == 0  # same fingerprint: reused, not retrained
    assert (run_dirs[0] / "model.pt").stat().st_mtime_ns == mtime

    report = evaluate_model(run_dirs[0], tiny_features, "test")
    assert [s.name for s in report.sequences] == ["park/test-00"]
    res = report.sequences[0]
    assert res.metrics.n_poses == res.pairs + 1 and res.metrics.aligned == "se3"
    from pairvo.core.trajectory_io import read_kitti_poses, read_tum

    assert len(read_kitti_poses(res.files["est_kitti"])) == res.pairs + 1
    assert len(read_tum(res.files["gt_tum"])) == res.pairs + 1
    assert evaluate_cli([str(run_dirs[0]), "--features", str(tiny_features), "--json"]) == 0
    metrics = json.loads((run_dirs[0] / "eval-test" / "metrics.json").read_text())
    assert metrics["camera_height_m"] == 1.65  # the height real pairs would get; rendered ones carry theirs
    # the network works in camera heights: the rendered sequence's own height turns it into metres
    seq = load_split(tiny_features, ["park"], "test", 64)[0]
    assert seq.heights is not None and 1.2 <= seq.heights[0] <= 2.0 and np.ptp(seq.heights) == 0


def test_bad_training_input_before_training(tiny_features, tmp_path):
    conf = load_scenario_config("night")  # the tiny dataset has only park sequences
    conf = conf.override(features=str(tiny_features), runs=str(tmp_path / "runs"))
    with pytest.raises(InputError, match="no 'train' sequences of scenario"):
        train_lstm(conf)
    conf = load_scenario_config("park")
    conf = conf.override(features=str(tmp_path / "nothing"), runs=str(tmp_path / "runs"))
    with pytest.raises(InputError, match="no feature dataset here"):
        train_lstm(conf)
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_mismatched_dataset_is_refused(tiny_features, tmp_path):
    import shutil

    conf = load_scenario_config("park")
    conf = conf.override(features=str(tiny_features), runs=str(tmp_path / "runs"), train={"max_epochs": 1})
    run_dir = train_lstm(conf, progress=False)
    from pairvo.features.preset import load_feature_preset

    def other_preset(manifest):  # every sequence's features made with other settings than the model's
        orb = load_feature_preset("orb")[0].to_dict()
        manifest["config"] = orb
        for entry in manifest["configs"].values():
            entry["config"] = orb

    for key, change, message in [
        ("config", other_preset, "cannot be scored on these features: it was trained on .* holds 'orb'"),
        ("schema_version", lambda m: m.update(schema_version=999), "schema version 999"),
    ]:
        copy = tmp_path / f"features-{key}"
        shutil.copytree(tiny_features, copy)
        manifest = json.loads((copy / "_manifest.json").read_text())
        change(manifest)
        (copy / "_manifest.json").write_text(json.dumps(manifest))
        with pytest.raises(InputError, match=message):
            evaluate_model(run_dir, copy, "test")


def test_streaming_inputs_equal_the_parquet_inputs(tiny_features):
    """PairStream + pair_tensors (what vo-infer uses) rebuild exactly what load_split reads."""
    import numpy as np

    from pairvo.features.pair import PairStream
    from pairvo.features.pair_tables import read_manifest
    from pairvo.features.preset import load_feature_preset
    from pairvo.features.road_plane import RoadTracker
    from pairvo.models.data import load_split
    from pairvo.models.sentences import pair_tensors
    from pairvo.pipelines.readers import open_sequence

    seq = load_split(tiny_features, ["park"], "test", 64)[0]
    source = next(s["source"] for s in read_manifest(tiny_features)["sequences"] if s["split"] == "test")
    reader = open_sequence(source)
    stream = PairStream(reader.intrinsics.K, load_feature_preset("sift")[0])
    road = RoadTracker()
    for i in range(len(reader)):
        frame = reader.read_frame(i)
        result = stream.push(frame.image, i, frame.timestamp)
        if result is None:
            continue
        tokens, mask, pairs = pair_tensors(result, 64, road)
        np.testing.assert_array_equal(tokens, seq.tokens[i - 1])
        np.testing.assert_array_equal(mask, seq.mask[i - 1])
        np.testing.assert_array_equal(pairs, seq.pairs[i - 1])


def test_dataset_of_another_preset_is_refused(tiny_features, tmp_path):
    """The scenario configs name their preset; a dataset extracted with another one (here: the
    same preset with the illumination normalisation switched off) is refused before training,
    unless the config (or --preset any) accepts any."""
    import shutil

    copy = tmp_path / "features"
    shutil.copytree(tiny_features, copy)
    manifest = json.loads((copy / "_manifest.json").read_text())
    for entry in manifest["configs"].values():
        entry["config"]["detect"]["normalise"] = "none"
    (copy / "_manifest.json").write_text(json.dumps(manifest))
    conf = load_scenario_config("park")
    assert conf.preset == "sift"
    conf = conf.override(features=str(copy), runs=str(tmp_path / "runs"), train={"max_epochs": 1})
    with pytest.raises(
        InputError,
        match=r"park/train-00 was extracted with other settings than preset 'sift' \(differing: detect.normalise\)",
    ):
        train_lstm(conf, progress=False)
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())
    conf = conf.override(preset="any")
    assert (train_lstm(conf, progress=False) / "summary.json").is_file()
