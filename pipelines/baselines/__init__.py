"""The baselines pairvo's LSTM is compared against, in the same harness (readers, splits, metrics).

* :class:`GeometricVO` — the essential-matrix pose stored per pair, scale from the training
  split's mean speed (``geometric``), from the road-plane cue × camera height (``ground_plane``,
  no learning), from that cue fused with the scale carried through tracked points
  (``ground_plane_tracked``, no learning) or from the ground truth (``geometric_oracle``, a reference).
* :class:`FlowSpeedRegression` — seed 000's road-flow speed regression + the stored rotation/direction.
* :class:`DeepVO` — seed 002's CNN-LSTM on raw frame pairs, trained on the CPU (``deepvo``), and
  with the same encoder, input and training seed 001's CNN-VO (``cnn_vo``: no recurrence, each pair
  on its own) and CNN-BiLSTM-VO (``cnn_bilstm_vo``: a bidirectional LSTM, windowed at test time).

Every baseline has ``name``, ``oracle``, ``config`` (a dataclass with defaults),
``fit(train, val) -> self``, ``predict(seq) -> (P, 6)`` relative motions ``[t, rotvec]`` of
``T_t⁻¹ T_{t+1}``, ``save(dir) -> Path``, ``load(dir)``, ``description`` (one line for a report)
and ``cost() -> dict`` (``parameters``, ``macs_per_pair``, ``passes_per_pair``, ``train_wall_time_s``,
``input``, ``uses_feature_stage``; the MACs are None for the non-neural ones). Defaults: ``configs/baselines.yaml``.

:func:`fit_baselines` is the stage: it fits every configured baseline on a feature dataset and
saves each under ``<out>/<name>-<fingerprint>``, reusing a finished one with the same fingerprint.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from enum import Enum
from pathlib import Path
from typing import Any

from pairvo import configs
from pairvo.core.config import Located, closest, where
from pairvo.core.errors import ConfigError, InputError
from pairvo.features.pair_tables import no_sequences, read_manifest

from .common import (
    BaselineSequence,
    count_macs,
    count_trainable,
    fingerprint,
    load_baseline_sequences,
    motion_net_macs_per_pair,
    options_config,
    read_json,
)
from .deepvo import DeepVO
from .deepvo_config import DeepVOConfig
from .deepvo_net import TemporalHead
from .flow_speed import FlowSpeedConfig, FlowSpeedRegression, Normalisation
from .geometric import GeometricConfig, GeometricVO, ScaleSource

logger = logging.getLogger("pairvo.baselines")

Baseline = GeometricVO | FlowSpeedRegression | DeepVO


class BaselineKind(str, Enum):
    GEOMETRIC = "geometric"
    GEOMETRIC_ORACLE = "geometric_oracle"
    GROUND_PLANE = "ground_plane"
    GROUND_PLANE_TRACKED = "ground_plane_tracked"
    FLOW_SPEED = "flow_speed"
    DEEPVO = "deepvo"
    CNN_VO = "cnn_vo"
    CNN_BILSTM_VO = "cnn_bilstm_vo"


_CLASSES: dict[BaselineKind, type[Baseline]] = {
    BaselineKind.GEOMETRIC: GeometricVO,
    BaselineKind.GEOMETRIC_ORACLE: GeometricVO,
    BaselineKind.GROUND_PLANE: GeometricVO,
    BaselineKind.GROUND_PLANE_TRACKED: GeometricVO,
    BaselineKind.FLOW_SPEED: FlowSpeedRegression,
    BaselineKind.DEEPVO: DeepVO,
    BaselineKind.CNN_VO: DeepVO,
    BaselineKind.CNN_BILSTM_VO: DeepVO,
}
#: the temporal head each of the DeepVO family's names stands for
_HEADS = {
    BaselineKind.DEEPVO: TemporalHead.LSTM,
    BaselineKind.CNN_VO: TemporalHead.NONE,
    BaselineKind.CNN_BILSTM_VO: TemporalHead.BILSTM,
}


def build_baseline(
    kind: BaselineKind | str, options: Mapping[str, Any] | None = None, at: str | None = None
) -> Baseline:
    """An unfitted baseline of ``kind`` with ``options`` over its config defaults (built with
    :func:`pairvo.core.config.build`: each option checked against its type and range, an unknown one
    naming the closest valid one, at its file and line when ``options`` comes from a YAML file;
    ``at``: where the baseline's key is, for the errors of the name itself)."""
    prefix = f"{at}: " if at else ""
    try:
        kind = BaselineKind(kind)
    except ValueError:
        known = [k.value for k in BaselineKind]
        raise ConfigError(
            f"{prefix}unknown baseline {kind!r}{closest(str(kind), known)}, expected one of {known}"
        ) from None
    if options is not None and not isinstance(options, Mapping):
        raise ConfigError(f"{prefix}baseline {kind.value}: options must be a mapping, got {type(options).__name__}")
    # the name decides the scale source or temporal head; a copy keeps the options' file and lines
    options = Located(
        options or {}, getattr(options, "source", None), getattr(options, "lines", None), getattr(options, "line", None)
    )
    if kind is BaselineKind.GEOMETRIC_ORACLE:
        options["scale"] = ScaleSource.ORACLE
    elif kind is BaselineKind.GROUND_PLANE:
        options["scale"] = ScaleSource.ROAD_PLANE
    elif kind is BaselineKind.GROUND_PLANE_TRACKED:
        options["scale"] = ScaleSource.ROAD_TRACKED
    elif kind is BaselineKind.GEOMETRIC:
        options.setdefault("scale", ScaleSource.TRAIN_MEAN_SPEED)
    elif kind in _HEADS:
        options.setdefault("head", _HEADS[kind])
    cls = _CLASSES[kind]
    config: Any = options_config(cls.config_cls, options, what=kind.value)
    obj = cls(config)
    if obj.name != kind.value:
        what = "head" if kind in _HEADS else "scale"
        raise ConfigError(f"{prefix}baseline {kind.value}: options make it {obj.name!r} ({what} belongs to the name)")
    return obj


def load_baselines_config(path: str | os.PathLike | None = None) -> dict[str, dict]:
    """``{baseline name: options}`` from a YAML file or config name (default ``baselines``:
    ``configs/baselines.yaml``, or ``$PAIRVO_CONFIGS``' own).

    Each top-level key is a :class:`BaselineKind`; a missing key means "not run". Options are
    checked here (:func:`build_baseline`), so a typo fails with the file's name and line (the
    option's, else the baseline's) before anything trains.
    """
    conf = configs.load_config(None, "baselines" if path is None else path)
    out = {}
    for name, options in conf.items():
        build_baseline(name, options, at=where(conf, name))
        out[str(name)] = options if options is not None else {}
    return out


def load_baseline(path: str | os.PathLike) -> Baseline:
    """A saved baseline folder, whatever its kind (read from its ``baseline.json``)."""
    path = Path(path)
    meta = read_json(path / "baseline.json", "baseline.json")
    try:
        kind = BaselineKind(meta.get("name"))
    except ValueError:
        raise InputError(path / "baseline.json", f"unknown baseline {meta.get('name')!r}") from None
    return _CLASSES[kind].load(path)


def fit_baselines(
    conf: dict[str, dict],
    features_dir: str | os.PathLike,
    scenarios: list[str],
    out_dir: str | os.PathLike,
    splits: tuple[str, str] = ("train", "val"),
    overwrite: bool = False,
) -> dict[str, Path]:
    """Fit each baseline of ``conf`` on ``scenarios`` of a feature dataset; → {name: saved folder}.

    The folder is ``<out_dir>/<name>-<fingerprint>``; the fingerprint covers the options, the
    feature dataset's fingerprint and the training/validation sequences. A folder that already
    holds a finished baseline is reused unless ``overwrite``.
    """
    features_dir, out_dir = Path(features_dir), Path(out_dir)
    manifest = read_manifest(features_dir) or {}
    train = load_baseline_sequences(features_dir, scenarios, splits[0])
    val = load_baseline_sequences(features_dir, scenarios, splits[1])
    if not train:
        raise no_sequences(features_dir, splits[0], list(scenarios))
    done = {}
    for name, options in conf.items():
        model = build_baseline(name, options)
        fp = fingerprint(
            name,
            model.config,
            features=manifest.get("fingerprint"),
            train=[s.name for s in train],
            val=[s.name for s in val],
        )
        folder = out_dir / f"{name}-{fp}"
        if (folder / "baseline.json").is_file() and not overwrite:
            logger.info("reusing %s (same fingerprint)", folder)
        else:
            logger.info("fitting %s on %d train / %d val sequences", name, len(train), len(val))
            model.fit(train, val)
            model.save(folder)
        done[name] = folder
    return done


__all__ = [
    "Baseline",
    "BaselineKind",
    "BaselineSequence",
    "DeepVO",
    "DeepVOConfig",
    "FlowSpeedConfig",
    "FlowSpeedRegression",
    "GeometricConfig",
    "GeometricVO",
    "Normalisation",
    "ScaleSource",
    "TemporalHead",
    "build_baseline",
    "count_macs",
    "count_trainable",
    "fingerprint",
    "fit_baselines",
    "load_baseline",
    "load_baseline_sequences",
    "load_baselines_config",
    "motion_net_macs_per_pair",
]
