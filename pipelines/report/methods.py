"""The methods the report scores: pairvo's LSTM and the baselines, trained or fitted per train
scenario through their own library functions (each artefact reused by its fingerprint), and what
each one costs."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from pairvo.core.errors import ConfigError, InputError
from pairvo.core.scenarios import ALL, SCENARIOS
from pairvo.models.motion_rules import trajectory_steps
from pairvo.pipelines.report.config import ReportConfig
from pairvo.pipelines.training.lstm import train_lstm
from pairvo.pipelines.training.scenario import load_scenario_config

logger = logging.getLogger("pairvo.report")

#: methods that read the feature dataset's matched pairs, so their per-frame cost includes the
#: feature stage (the DeepVO family reads raw frames); a baseline's ``cost()["uses_feature_stage"]``
#: overrides this
FEATURE_STAGE_METHODS = frozenset(
    {
        "pairvo_lstm",
        "pairvo_shipped",
        "geometric",
        "ground_plane",
        "ground_plane_tracked",
        "geometric_oracle",
        "flow_speed",
    }
)
#: pairvo's own methods (the rest are baselines, fitted by :func:`fit_baselines_for`)
PAIRVO_METHODS = ("pairvo_lstm", "pairvo_shipped")
#: methods that take the ground truth's step length: references, not competitors
ORACLES = frozenset({"geometric_oracle"})
#: one line per method, shown in the report's method table
DESCRIPTIONS = {
    "pairvo_lstm": "pairvo: the LSTM over FLANN_PSC-RANSAC matched-pair sentences, metric 6-DoF motion",
    "pairvo_shipped": "pairvo's shipped model for the train scenario (models/pretrained/; weights trained by "
    "`make models` on the corpus), scored as shipped, not retrained here",
    "geometric": "E rotation and direction, step = training-set mean speed × dt, no learning",
    "ground_plane": "E rotation and direction, step from the road-plane cue × camera height, "
    "5-pair running median, no learning",
    "ground_plane_tracked": "E rotation and direction, step from the road-plane cue fused with the scale carried "
    "through tracked points (three-view relative scale) × camera height, no learning",
    "geometric_oracle": "E rotation and direction, ground-truth step length (a reference, not a competitor)",
    "flow_speed": "seed 000: road-flow speed regression, E rotation and direction",
    "deepvo": "seed 002: DeepVO-style CNN-LSTM on raw frame pairs",
}


class LstmMethod:
    """pairvo: the LSTM over matched-pair sentences (its own run folder per train scenario)."""

    name, oracle = "pairvo_lstm", False

    def __init__(self, run_dir: Path):
        from pairvo.models.train import load_model  # torch and lightning only when a model is loaded

        self.run_dir = run_dir
        self.net, self.meta = load_model(run_dir)

    def predict(self, seq) -> np.ndarray:
        """(N, 6) relative motion per pair of ``seq`` (a :class:`pairvo.pipelines.baselines.BaselineSequence`),
        as streaming composes it (:func:`pairvo.models.motion_rules.trajectory_steps`: held still without
        image motion)."""
        from pairvo.models.train import predict_sequence  # torch only with a model (loaded by __init__)

        budget = self.meta["feature_spec"]["tokens_per_pair"]
        if seq.tensors.tokens.shape[1] != budget:
            raise ConfigError(
                f"{self.run_dir}: the model reads {budget} tokens per pair, the report loaded "
                f"{seq.tensors.tokens.shape[1]}; give every scenario config the same tokens_per_pair"
            )
        return trajectory_steps(
            predict_sequence(self.net, seq.tensors),
            seq.tensors.pairs,
            self.run_dir,
            heights=seq.tensors.height_scale()[:, 0],
        )

    def cost(self) -> dict:
        """Parameters and training wall time from the run's summary.json, and the network's MACs for
        one pair of ``tokens_per_pair`` tokens (``pairvo.pipelines.baselines.common``'s counter; None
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


class ShippedMethod(LstmMethod):
    """pairvo's shipped model for one train scenario (``models/pretrained/<train>/``, trained by
    ``make models`` on the corpus): :class:`LstmMethod` over its ``model.pt``, never trained here.
    ``card``: its ``card.json``."""

    name = "pairvo_shipped"

    def __init__(self, folder: Path, card: dict):
        super().__init__(folder)
        self.card = card

    def cost(self) -> dict:
        """:meth:`LstmMethod.cost` with the parameters and training wall time from the card
        (``parameters``, ``wall_time_s``: its training run's summary, :func:`pairvo.pipelines.corpus.ship.model_card`):
        a shipped folder has no summary.json."""
        out = super().cost()
        if self.card.get("parameters") is not None:
            out["parameters"] = int(self.card["parameters"])
        out["train_wall_time_s"] = self.card.get("wall_time_s")
        return out


def shipped_mismatch(meta: dict, manifest: dict, tokens_per_pair: int) -> str | None:
    """Why a shipped model (its metadata ``meta``) cannot be scored on the report's dataset
    (``manifest``, loaded at ``tokens_per_pair`` tokens), or None: its feature columns, its tokens per
    pair, its extraction preset (by content) and its camera width (within
    :data:`pairvo.models.session.RESIZE_TOLERANCE` of every test sequence's) must be the dataset's."""
    from pairvo.features.schema import SCHEMA_VERSION
    from pairvo.models.feature_spec import check_spec, features_mismatch
    from pairvo.models.session import RESIZE_TOLERANCE

    spec = meta.get("feature_spec") or {}
    try:
        check_spec(spec, SCHEMA_VERSION, "the model")
    except InputError as exc:
        return str(exc)
    if spec.get("tokens_per_pair") != tokens_per_pair:
        return f"it reads {spec.get('tokens_per_pair')} tokens per pair, the report loads {tokens_per_pair}"
    test = [e for e in manifest.get("sequences", []) if e.get("split") == "test"]
    why = features_mismatch(meta, manifest, test)  # the check evaluate runs: by content, per scored sequence
    if why is not None:
        return why
    width = (spec.get("camera") or {}).get("width")
    if not width:
        return "its feature spec gives no camera width"
    widths = sorted({int(e["intrinsics"]["width"]) for e in test if e.get("intrinsics")})
    off = [w for w in widths if abs(w / float(width) - 1.0) > RESIZE_TOLERANCE]
    if off:
        return f"it was trained on {int(width)} px wide images, the dataset's test sequences are {off} px wide"
    return None


def shipped_method_for(
    config: ReportConfig, train: str, notes: list[str], root: Path | None = None
) -> dict[str, ShippedMethod]:
    """{"pairvo_shipped": the shipped model of ``train``} (``models/pretrained/<train>/``, or under
    ``root`` / ``$PAIRVO_PRETRAINED``), nothing trained; {} when it is missing or its feature spec does
    not match the report's dataset, with a warning logged and a line appended to ``notes`` (the
    report's notes): a model is never scored on features it was not trained on."""
    from pairvo.features.pair_tables import read_manifest
    from pairvo.models.pretrained import read_card, shipped_dir

    why = None
    try:
        folder, card = shipped_dir(train, root), read_card(train, root)
        method = ShippedMethod(folder, card)
    except InputError as exc:
        why = str(exc)
    else:
        budget = load_scenario_config(config.train_scenarios[0]).tokens_per_pair  # as the test sets load
        why = shipped_mismatch(method.meta, read_manifest(config.features) or {}, budget)
    if why is None:
        return {"pairvo_shipped": method}
    logger.warning("pairvo_shipped trained on %s is not scored: %s", train, why)
    notes.append(f"pairvo_shipped trained on {train}: not scored, {why}.")
    return {}


def lstm_macs_per_pair(net, meta: dict) -> int | None:
    """MACs of pairvo's network for one pair, by the baselines' counter where it exists; else None."""
    try:
        from pairvo.pipelines.baselines import common  # imports torch; a missing counter is allowed (None)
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


def train_lstm_for(config: ReportConfig, train: str, features: Path, runs: Path, seed: int | None = None) -> Path:
    """pairvo's LSTM trained on ``train`` (``configs/scenarios/<train>.yaml`` with the report's
    ``lstm`` overrides, and ``train.seed`` = ``seed`` where given); → its run folder (reused when
    its fingerprint matches; the fingerprint covers the seed, so every seed has its own)."""
    overrides = {**(config.lstm or {}), **({} if seed is None else {"seed": int(seed)})}
    sc = load_scenario_config(train).override(features=features, runs=runs, train=overrides)
    return train_lstm(sc, progress=False)


def fit_baselines_for(
    config: ReportConfig, train: str, features: Path, runs: Path, seed: int | None = None, seeded_only: bool = False
) -> dict[str, Any]:
    """The configured baselines fitted on ``train``'s train/val splits (reused by fingerprint);
    → {name: fitted baseline}. ``seed``: every baseline whose config has a ``seed`` (the DeepVO
    family) is fitted with this one instead of its own (the fingerprint covers the config, so each
    seed keeps its own folder); ``seeded_only``: only those (the others are deterministic)."""
    from pairvo.pipelines.baselines import build_baseline, fit_baselines, load_baseline, load_baselines_config  # torch

    settings = load_baselines_config(config.baselines)
    wanted = {m: settings.get(m, {}) for m in config.methods if m not in PAIRVO_METHODS}
    if seed is not None:
        seeded = {m for m, options in wanted.items() if hasattr(build_baseline(m, options).config, "seed")}
        wanted = {
            m: {**options, "seed": int(seed)} if m in seeded else options
            for m, options in wanted.items()
            if m in seeded or not seeded_only
        }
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
