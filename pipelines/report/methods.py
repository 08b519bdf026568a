"""The methods the report scores: pairvo's LSTM and the baselines, trained or fitted per train
scenario through their own library functions (each artefact reused by its fingerprint), and what
each one costs."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import ConfigError
from core.scenarios import ALL, SCENARIOS
from pipelines.report.config import ReportConfig
from pipelines.training.lstm import train_lstm
from pipelines.training.scenario import load_scenario_config

logger = logging.getLogger("pairvo.report")

#: methods that read the feature dataset's matched pairs, so their per-frame cost includes the
#: feature stage (the DeepVO family reads raw frames); a baseline's ``cost()["uses_feature_stage"]``
#: overrides this
FEATURE_STAGE_METHODS = frozenset({"pairvo_lstm", "geometric", "ground_plane", "geometric_oracle", "flow_speed"})
#: methods that take the ground truth's step length: references, not competitors
ORACLES = frozenset({"geometric_oracle"})
#: one line per method, shown in the report's method table
DESCRIPTIONS = {
    "pairvo_lstm": "pairvo: the LSTM over FLANN_PSC-RANSAC matched-pair sentences, metric 6-DoF motion",
    "geometric": "E rotation and direction, step = training-set mean speed × dt, no learning",
    "ground_plane": "E rotation and direction, step from the road-plane cue × camera height, "
    "5-pair running median, no learning",
    "geometric_oracle": "E rotation and direction, ground-truth step length (a reference, not a competitor)",
    "flow_speed": "seed 000: road-flow speed regression, E rotation and direction",
    "deepvo": "seed 002: DeepVO-style CNN-LSTM on raw frame pairs",
}


class LstmMethod:
    """pairvo: the LSTM over matched-pair sentences (its own run folder per train scenario)."""

    name, oracle = "pairvo_lstm", False

    def __init__(self, run_dir: Path):
        from models.train import load_model  # torch and lightning only when a model is loaded

        self.run_dir = run_dir
        self.net, self.meta = load_model(run_dir)

    def predict(self, seq) -> np.ndarray:
        """(N, 6) relative motion per pair of ``seq`` (a :class:`pipelines.baselines.BaselineSequence`)."""
        from models.train import predict_sequence  # torch only with a model (loaded by __init__)

        budget = self.meta["feature_spec"]["tokens_per_pair"]
        if seq.tensors.tokens.shape[1] != budget:
            raise ConfigError(
                f"{self.run_dir}: the model reads {budget} tokens per pair, the report loaded "
                f"{seq.tensors.tokens.shape[1]}; give every scenario config the same tokens_per_pair"
            )
        return predict_sequence(self.net, seq.tensors)

    def cost(self) -> dict:
        """Parameters and training wall time from the run's summary.json, and the network's MACs for
        one pair of ``tokens_per_pair`` tokens (``pipelines.baselines.common``'s counter; None
        without it). The feature stage is not included (the report times it separately)."""
        summary = {}
        try:
            summary = json.loads((self.run_dir / "summary.json").read_text())
        except (OSError, ValueError):
            pass
        params = summary.get("parameters")
        if params is None:
            params = int(sum(p.numel() for p in self.net.parameters() if p.requires_grad))
        return {
            "parameters": params,
            "macs_per_pair": lstm_macs_per_pair(self.net, self.meta),
            "passes_per_pair": 1.0,
            "train_wall_time_s": summary.get("wall_time_s"),
            "input": f"one matched-pair sentence ({self.meta['feature_spec']['tokens_per_pair']} tokens)",
        }


def lstm_macs_per_pair(net, meta: dict) -> int | None:
    """MACs of pairvo's network for one pair, by the baselines' counter where it exists; else None."""
    try:
        from pipelines.baselines import common  # imports torch; a missing counter is allowed (None)
    except ImportError:
        return None
    budget = int(meta["feature_spec"]["tokens_per_pair"])
    try:
        if hasattr(common, "motion_net_macs_per_pair"):
            return int(common.motion_net_macs_per_pair(net, budget))
        if hasattr(common, "count_macs"):
            import torch  # torch only when MACs are counted

            tokens = torch.zeros(1, 1, budget, net.cfg.token_dim)
            mask = torch.ones(1, 1, budget, dtype=torch.bool)
            return int(common.count_macs(net, tokens, mask, torch.zeros(1, 1, net.cfg.pair_dim)))
    except Exception as exc:  # a counter that cannot read this network: the table shows "–"
        logger.warning("pairvo_lstm: MACs not counted: %s", exc)
    return None


def scenarios_of(train: str) -> list[str]:
    """The rendered scenarios whose splits train scenario ``train`` reads (``all``: every one)."""
    return list(SCENARIOS) if train == ALL else [train]


def train_lstm_for(config: ReportConfig, train: str, features: Path, runs: Path) -> Path:
    """pairvo's LSTM trained on ``train`` (``configs/scenarios/<train>.yaml`` with the report's
    ``lstm`` overrides); → its run folder (reused when its fingerprint matches)."""
    sc = load_scenario_config(train).override(features=features, runs=runs, train=config.lstm)
    return train_lstm(sc, progress=False)


def fit_baselines_for(config: ReportConfig, train: str, features: Path, runs: Path) -> dict[str, Any]:
    """The configured baselines fitted on ``train``'s train/val splits (reused by fingerprint);
    → {name: fitted baseline}."""
    from pipelines.baselines import fit_baselines, load_baseline, load_baselines_config  # imports torch

    settings = load_baselines_config(config.baselines)
    wanted = {m: settings.get(m, {}) for m in config.methods if m != "pairvo_lstm"}
    folders = fit_baselines(wanted, features, scenarios_of(train), runs / "baselines" / train)
    return {name: load_baseline(folder) for name, folder in folders.items()}


def method_cost(name: str, method) -> dict:
    """A method's ``cost()`` (parameters, MACs per pair, training wall time, …) where it has one;
    the keys it lacks are None. Never fails the report: a cost that cannot be had is "–"."""
    out = {
        "parameters": None,
        "macs_per_pair": None,
        "passes_per_pair": None,
        "train_wall_time_s": None,
        "input": None,
        "uses_feature_stage": name in FEATURE_STAGE_METHODS,
    }
    fn = getattr(method, "cost", None)
    if callable(fn):
        try:
            got = dict(fn() or {})
        except Exception as exc:
            logger.warning("%s: cost() failed: %s", name, exc)
            got = {}
        for alias in ("train_seconds", "training_seconds", "train_s"):
            if got.get("train_wall_time_s") is None and got.get(alias) is not None:
                got["train_wall_time_s"] = got[alias]
        out.update({k: got[k] for k in out if k in got})
    return out
