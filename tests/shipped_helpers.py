"""A folder of shipped models for tests: what ``make models`` writes under models/pretrained/, built
from an untrained model and its ONNX export, with a model card."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from pairvo.features.preset import load_feature_preset
from pairvo.models.export import export_onnx
from pairvo.models.feature_spec import PAIR_FEATURES, TOKEN_FEATURES, feature_spec
from pairvo.models.net import MotionNet, MotionNetConfig
from pairvo.models.train import save_model


def save_shipped(
    root: Path,
    name: str,
    preset: str = "orb",
    camera: dict | None = None,
    tokens_per_pair: int = 64,
    run_fingerprint: str | None = None,
) -> Path:
    """``root/name/`` with model.pt (an untrained MotionNet, torch seed 0, whose metadata names
    ``preset``, ``camera`` and ``tokens_per_pair`` as train-lstm's would), model.onnx and card.json."""
    conf, chunk = load_feature_preset(preset)
    torch.manual_seed(0)
    net = MotionNet(MotionNetConfig(token_dim=len(TOKEN_FEATURES), pair_dim=len(PAIR_FEATURES))).eval()
    folder = root / name
    folder.mkdir(parents=True, exist_ok=True)
    fp = run_fingerprint or f"fp-{name}"
    meta = {
        "feature_spec": feature_spec(tokens_per_pair, camera),
        "train_scenarios": [name],
        "scenario": name,
        "run_fingerprint": fp,
        "feature_config": conf.to_dict(),
        "features_fingerprint": conf.fingerprint(chunk_frames=chunk),
    }
    save_model(folder / "model.pt", net, meta)
    export_onnx(folder, folder / "model.onnx")
    # the keys vo-infer and the report read from pairvo.pipelines.corpus.ship.model_card's card
    card = {"format": "pairvo-model-card/1", "name": name, "run_fingerprint": fp, "wall_time_s": 12.5}
    (folder / "card.json").write_text(json.dumps(card, indent=2) + "\n")
    return folder
