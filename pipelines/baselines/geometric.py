"""Classical monocular VO on pairvo's own matches: the essential-matrix pose of every pair.

Rotation and unit translation direction are the ones ``extract-features`` stored per pair
(``e_r``, ``e_t``: ``cv2.findEssentialMat`` + ``recoverPose`` on the PSC-RANSAC inliers, in
camera-t axes, ``T_t⁻¹ T_{t+1}``). Monocular geometry has no scale, so each step's length comes from

* ``ScaleSource.TRAIN_MEAN_SPEED`` — the training split's mean speed × the pair's dt (a competitor);
* ``ScaleSource.ORACLE`` — the ground-truth step length ("oracle scale": a reference, not a competitor).

A flagged pair (status ≠ ok, or a non-finite pose) carries the previous ok pair's rotation and
direction (constant velocity; identity and straight ahead before the first ok pair); its step
length still comes from the scale source, so the oracle reproduces every ground-truth step length.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np

from ..atomic import atomic_dir
from .common import (BaselineSequence, carry_forward, check_saved, compose_motion, config_from_dict,
                     geometry_prior, gt_speeds, gt_step_lengths, pair_dt, read_json, write_json)


class ScaleSource(str, Enum):
    TRAIN_MEAN_SPEED = "train_mean_speed"
    ORACLE = "oracle"


@dataclass
class GeometricConfig:
    scale: ScaleSource = ScaleSource.TRAIN_MEAN_SPEED

    def __post_init__(self):
        self.scale = ScaleSource(self.scale)


class GeometricVO:
    """Essential-matrix VO with an external scale. ``predict`` → (P, 6) ``[t, rotvec]``."""

    config_cls = GeometricConfig

    def __init__(self, config: GeometricConfig | dict | None = None):
        self.config = config if isinstance(config, GeometricConfig) else config_from_dict(GeometricConfig, config)
        self.mean_speed: float | None = None  # m/s over every training pair
        self.fit_summary: dict = {}

    @property
    def name(self) -> str:
        return "geometric_oracle" if self.oracle else "geometric"

    @property
    def oracle(self) -> bool:
        return self.config.scale is ScaleSource.ORACLE

    def fit(self, train: list[BaselineSequence], val: list[BaselineSequence]) -> "GeometricVO":
        """The training split's mean speed (the only parameter; the oracle needs none, but keeps it)."""
        if not train:
            raise ValueError("the training split has no sequences")
        speeds = np.concatenate([gt_speeds(s.tensors) for s in train])
        speeds = speeds[np.isfinite(speeds)]
        if not len(speeds):
            raise ValueError("no training pair has a finite ground-truth speed")
        self.mean_speed = float(speeds.mean())
        self.fit_summary = {"train_pairs": int(len(speeds)), "mean_speed_mps": self.mean_speed,
                            "train_sequences": [s.name for s in train]}
        return self

    def step_lengths(self, seq: BaselineSequence) -> np.ndarray:
        """(P,) metres per pair from the scale source."""
        if self.oracle:
            return gt_step_lengths(seq.tensors)
        if self.mean_speed is None:
            raise ValueError(f"{self.name}: fit() before predict()")
        return self.mean_speed * pair_dt(seq.tensors)

    def predict(self, seq: BaselineSequence) -> np.ndarray:
        """(P, 6) float64 relative motions ``[t, rotvec]``."""
        rot, direction, ok = geometry_prior(seq.tensors)
        rot, direction = carry_forward(rot, direction, ok)
        return compose_motion(rot, direction, self.step_lengths(seq))

    def save(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        with atomic_dir(path) as tmp:
            write_json(tmp / "baseline.json", {"name": self.name, "config": self.config,
                                               "mean_speed": self.mean_speed, "fit": self.fit_summary})
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "GeometricVO":
        path = Path(path)
        meta = read_json(path / "baseline.json", "baseline.json")
        obj = cls(meta["config"])
        check_saved(meta, obj.name, path / "baseline.json")
        obj.mean_speed = meta.get("mean_speed")
        obj.fit_summary = meta.get("fit", {})
        return obj
