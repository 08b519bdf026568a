"""The one compatibility rule of a model and a dataset (:func:`pairvo.models.feature_spec.settings_differ`):
the extraction settings must be equal; the preset's name and the job's chunk size do not count. Every
job that checks it (train-lstm, evaluate, the scenario report's shipped models, vo-infer's ``--preset``)
takes a dataset that differs from the model only in ``chunk_frames`` and refuses another preset's."""

from __future__ import annotations

from pathlib import Path

import pytest

from pairvo.core.errors import ConfigError, InputError
from pairvo.features.pair import FeatureConfig
from pairvo.features.preset import load_feature_preset
from pairvo.models.feature_spec import dataset_mismatch, feature_spec, features_mismatch, settings_differ

WIDTH = 620
TOKENS = 64


def _model(preset: str) -> dict:
    """A model's metadata as train-lstm writes it: trained on ``preset`` at the preset's chunk size."""
    conf, chunk = load_feature_preset(preset)
    return {
        "feature_spec": feature_spec(TOKENS, {"width": WIDTH, "height": 188, "fx": 359.0}),
        "feature_config": conf.to_dict(),
        "features_fingerprint": conf.fingerprint(chunk_frames=chunk),
    }


def _dataset(conf: FeatureConfig, chunk: int) -> dict:
    """A feature dataset's manifest: park train/val/test sequences extracted with ``conf`` in chunks of ``chunk``."""
    fp = conf.fingerprint(chunk_frames=chunk)
    sequences = [
        {
            "scenario": "park",
            "sequence": f"{split}-00",
            "split": split,
            "fingerprint": fp,
            "intrinsics": {"width": WIDTH},
        }
        for split in ("train", "val", "test")
    ]
    return {
        "fingerprint": fp,
        "chunk_frames": chunk,
        "configs": {fp: {"config": conf.to_dict()}},
        "sequences": sequences,
    }


def _jobs(meta: dict, manifest: dict, tmp_path: Path) -> dict[str, str | None]:
    """What each job says of ``manifest`` for the model ``meta`` (None: it takes it)."""
    from pairvo.models.session import resolve_feature_config
    from pairvo.pipelines.report.methods import shipped_mismatch
    from pairvo.pipelines.training.lstm import check_dataset_preset

    out: dict[str, str | None] = {}
    test = [e for e in manifest["sequences"] if e["split"] == "test"]
    out["evaluate"] = features_mismatch(meta, manifest, test)  # what evaluate_model asks
    out["scenario-report"] = shipped_mismatch(meta, manifest, TOKENS)
    try:  # train-lstm: the scenario config's preset (the model's) against the dataset
        check_dataset_preset(manifest, meta["feature_config"]["name"], tmp_path, ["park"], ["train", "val"])
        out["train-lstm"] = None
    except InputError as exc:
        out["train-lstm"] = str(exc)
    # vo-infer --preset: the dataset's preset file (its own chunk size) against the model
    have = FeatureConfig.from_dict(manifest["configs"][manifest["fingerprint"]]["config"])
    preset = tmp_path / "dataset_preset.yaml"
    preset.write_text(_yaml(have, manifest["chunk_frames"]))
    try:
        resolve_feature_config(meta, preset)
        out["vo-infer"] = None
    except ConfigError as exc:
        out["vo-infer"] = str(exc)
    return out


def _yaml(conf: FeatureConfig, chunk: int) -> str:
    import yaml

    return yaml.safe_dump({**conf.to_dict(), "job": {"chunk_frames": chunk}})


def test_a_dataset_that_differs_only_in_chunk_frames_is_taken_by_every_job(tmp_path):
    meta = _model("sift")
    conf, chunk = load_feature_preset("sift")
    assert chunk != 3
    manifest = _dataset(conf, 3)
    assert manifest["fingerprint"] != meta["features_fingerprint"]  # the chunk size is in the dataset's key ...
    assert settings_differ(conf, FeatureConfig.from_dict(meta["feature_config"])) == ()  # ... not in the rule
    assert _jobs(meta, manifest, tmp_path) == dict.fromkeys(("evaluate", "scenario-report", "train-lstm", "vo-infer"))


def test_a_renamed_copy_of_the_preset_is_the_preset(tmp_path):
    conf, _ = load_feature_preset("sift")
    renamed = FeatureConfig.from_dict({**conf.to_dict(), "name": "my_sift"})
    assert dataset_mismatch(conf, _dataset(renamed, 7)) is None
    assert set(_jobs(_model("sift"), _dataset(renamed, 7), tmp_path).values()) == {None}


def test_another_presets_dataset_is_refused_by_every_job_naming_what_differs(tmp_path):
    meta = _model("orb")
    sift, chunk = load_feature_preset("sift")
    said = _jobs(meta, _dataset(sift, chunk), tmp_path)
    assert all(said.values()), said
    assert "detect.detector" in said["evaluate"] and "detect.detector" in said["train-lstm"]
    assert said["scenario-report"] == said["evaluate"]  # the same function's words
    assert "not the one the model was trained on" in said["vo-infer"]
    found = dataset_mismatch(FeatureConfig.from_dict(meta["feature_config"]), _dataset(sift, chunk))
    assert found is not None and found.holder == "the dataset" and "detect.detector" in found.differing


def test_one_setting_changed_is_named(tmp_path):
    conf, chunk = load_feature_preset("sift")
    other = FeatureConfig.from_dict({**conf.to_dict(), "detect": {**conf.to_dict()["detect"], "normalise": "none"}})
    assert settings_differ(conf, other) == ("detect.normalise",)
    with pytest.raises(
        InputError, match=r"sequence park/train-00 was extracted with other settings than preset 'sift' "
    ):
        from pairvo.pipelines.training.lstm import check_dataset_preset

        check_dataset_preset(_dataset(other, chunk), "sift", tmp_path, ["park"], ["train", "val"])


def test_an_older_model_without_its_config_is_compared_by_its_fingerprint_which_covers_the_chunk(tmp_path):
    meta = {k: v for k, v in _model("sift").items() if k != "feature_config"}
    conf, chunk = load_feature_preset("sift")
    assert features_mismatch(meta, _dataset(conf, chunk)) is None
    assert "it was trained on features" in features_mismatch(meta, _dataset(conf, 3))
