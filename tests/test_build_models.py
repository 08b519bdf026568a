"""``make models`` on a small configuration of the shipped recipe (configs/corpus.yaml), end to end:
render → features → train over two seeds → the corpus report → the shipped folders, their cards,
and the same bytes when the training is redone from scratch."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from pairvo import configs
from pairvo.pipelines.build_models import cli

#: the real clips the tiny recipe's report scores and ships streams of: {set name: KITTI sequence}
REAL_CLIPS = {"kitti_06": "06", "kitti_01": "01"}


def tiny_recipe(root: Path, shared_data: Path) -> Path:
    """configs/corpus.yaml cut down: the park scenario, 12 frames a split, two seeds, two methods."""
    recipe = yaml.safe_load(configs.config_path(None, "corpus").read_text())
    recipe.update(out=str(root / "out"), workers=1)
    recipe["synth"] = [{"scenario": "park", "split": s, "sequences": 1, "frames": 12} for s in ("train", "val", "test")]
    recipe["report_overrides"].update(
        train_scenarios=["park"],
        test_scenarios=["park"],
        seeds=[0, 1],
        methods=["pairvo_lstm", "ground_plane"],
        lstm={**recipe["report_overrides"]["lstm"], "max_epochs": 2},
        real={
            "clips": {name: str(shared_data / "kitti" / f"{clip}-clip") for name, clip in REAL_CLIPS.items()},
            "derived_night": False,
            "compare_normalisations": False,
        },
    )
    recipe["ship"].update(names=["park"], real_scales=[0.5])
    path = root / "corpus.yaml"
    path.write_text(yaml.safe_dump(recipe, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def shipped(tmp_path_factory, shared_data) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("corpus")
    recipe = tiny_recipe(root, shared_data)
    assert cli(["--config", str(recipe), "--to", str(root / "pretrained"), "--no-progress"]) == 0
    return root, recipe


def test_shipped_folder_and_card(shipped):
    root, _ = shipped
    folder = root / "pretrained" / "park"
    assert sorted(p.name for p in folder.iterdir()) == ["card.json", "model.onnx", "model.pt"]
    card = json.loads((folder / "card.json").read_text())
    assert card["name"] == "park" and card["seed"] == 0 and card["preset"] == "sift"
    assert card["stop"]["rule"] in {"threshold", "patience", "max_epochs"}
    # the recipe's lstm: block over the scenario config's train: section
    assert card["train_config"]["patience"] == 3 and card["train_config"]["max_epochs"] == 2
    assert card["training_resolution"] == [620, 188]
    for name, entry in card["files"].items():
        assert entry["bytes"] == (folder / name).stat().st_size
    park = card["results"]["test_sets"]["park"]
    assert card["results"]["seeds"] == [0, 1]
    assert len(park["values"]["ate_se3_m"]) == 2
    assert park["mean"]["ate_se3_m"] == pytest.approx(np.mean(park["values"]["ate_se3_m"]))
    streams = card["results"]["real_stream"]
    assert sorted(streams) == ["kitti_01/scale_0.5", "kitti_06/scale_0.5"]  # every real clip, every scale
    assert streams["kitti_06/scale_0.5"]["input_size"] == [613, 185]
    assert streams["kitti_01/scale_0.5"]["input_size"] == [620, 188]
    assert all(np.isfinite(s["drift_pct"]) for s in streams.values())
    # no path of the machine that built it
    assert str(root) not in (folder / "model.onnx").read_bytes().decode("latin-1")
    assert str(root) not in (folder / "model.pt").read_bytes().decode("latin-1")


def test_shipped_model_streams(shipped):
    from pairvo.models.session import VOModel

    root, _ = shipped
    vo = VOModel.load(root / "pretrained" / "park" / "model.onnx", "onnx", None, 1)
    assert vo.tokens_per_pair == json.loads((root / "pretrained" / "park" / "card.json").read_text())["tokens_per_pair"]


def test_retraining_from_scratch_gives_the_same_bytes(shipped):
    root, recipe = shipped
    before = {f: (root / "pretrained" / "park" / f).read_bytes() for f in ("model.pt", "model.onnx")}
    shutil.rmtree(root / "out" / "runs")  # the renders and features stay: the training is redone
    assert cli(["--config", str(recipe), "--to", str(root / "again"), "--no-progress"]) == 0
    for f, data in before.items():
        assert (root / "again" / "park" / f).read_bytes() == data, f


def test_every_real_clip_is_streamed_at_every_scale(tmp_path, monkeypatch):
    """The card's real_stream: one entry per real clip of the report × ship.real_scales, keyed
    <set>/scale_<s>; a clip whose folder is not there is left out."""
    import pairvo.pipelines.corpus.ship as ship

    calls = []
    monkeypatch.setattr(
        ship, "stream_real_clip", lambda model, clip, s, h: calls.append((clip.name, s, h)) or {"drift_pct": s}
    )
    (tmp_path / "06-clip").mkdir()
    (tmp_path / "01-clip").mkdir()
    clips = {"kitti_06": tmp_path / "06-clip", "kitti_01": tmp_path / "01-clip", "gone": tmp_path / "no-clip"}
    real = ship.real_streams(tmp_path / "model", clips, (1.0, 0.5), 1.65, "park")
    assert list(real) == ["kitti_06/scale_1", "kitti_06/scale_0.5", "kitti_01/scale_1", "kitti_01/scale_0.5"]
    assert calls == [("06-clip", 1.0, 1.65), ("06-clip", 0.5, 1.65), ("01-clip", 1.0, 1.65), ("01-clip", 0.5, 1.65)]
