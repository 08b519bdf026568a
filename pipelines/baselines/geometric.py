"""Classical monocular VO on pairvo's own matches: the essential-matrix pose of every pair.

Rotation and unit translation direction are the ones ``extract-features`` stored per pair
(``e_r``, ``e_t``: ``cv2.findEssentialMat`` + ``recoverPose`` on the PSC-RANSAC inliers, in
camera-t axes, ``T_t⁻¹ T_{t+1}``). Monocular geometry has no scale, so each step's length comes from

* ``ScaleSource.TRAIN_MEAN_SPEED`` — the training split's mean speed × the pair's dt (a competitor);
* ``ScaleSource.ORACLE`` — the ground-truth step length ("oracle scale": a reference, not a competitor);
* ``ScaleSource.ROAD_PLANE`` — the road-plane cue (``ground_plane``, a competitor, no learning):
  step = camera height × the causal running median of the last ``road_window`` valid road
  steps (the ``road_step`` pair column: the pair's road inliers refitted with the running-median
  road normal, in camera heights, ``pairvo.features.road_plane.road_cue``; valid: > 0 from a plane
  with ≥ ``road_min_inliers`` inliers). A pair without a valid cue keeps the
  previous pair's step; before the first valid one the step is the training mean speed × dt.

A flagged pair (status ≠ ok, or a non-finite pose) carries the previous ok pair's rotation and
direction (constant velocity; identity and straight ahead before the first ok pair); its step
length still comes from the scale source, so the oracle reproduces every ground-truth step length.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Annotated

import numpy as np

from pairvo.core.atomic import atomic_dir
from pairvo.core.config import Range, check_ranges
from pairvo.features.road_plane import RoadTracker

from .common import (
    BaselineSequence,
    carry_forward,
    check_saved,
    compose_motion,
    geometry_prior,
    gt_speeds,
    gt_step_lengths,
    options_config,
    pair_column,
    pair_dt,
    read_json,
    write_json,
)


class ScaleSource(str, Enum):
    TRAIN_MEAN_SPEED = "train_mean_speed"
    ORACLE = "oracle"
    ROAD_PLANE = "road_plane"
    ROAD_TRACKED = "road_tracked"


#: the baseline's name for each scale source
NAMES = {
    ScaleSource.TRAIN_MEAN_SPEED: "geometric",
    ScaleSource.ORACLE: "geometric_oracle",
    ScaleSource.ROAD_PLANE: "ground_plane",
    ScaleSource.ROAD_TRACKED: "ground_plane_tracked",
}
#: one line per scale source, for a report's method table
DESCRIPTIONS = {
    ScaleSource.TRAIN_MEAN_SPEED: "E rotation and direction, step = training-set mean speed × dt, no learning",
    ScaleSource.ROAD_PLANE: "E rotation and direction, step from the road-plane cue × camera height, "
    "running median, no learning",
    ScaleSource.ROAD_TRACKED: "E rotation and direction, step from the road-plane cue fused with the scale "
    "carried through tracked points × camera height, no learning",
    ScaleSource.ORACLE: "E rotation and direction, ground-truth step length (a reference, not a competitor)",
}


@dataclass(frozen=True)
class GeometricConfig:
    scale: ScaleSource = ScaleSource.TRAIN_MEAN_SPEED
    #: ROAD_PLANE: valid road_inv_d values in the causal running median
    road_window: Annotated[int, Range(ge=1)] = 5
    #: ROAD_PLANE: fewer plane inliers and the pair's cue is unused (extractor's min)
    road_min_inliers: Annotated[int, Range(ge=0)] = 8

    def __post_init__(self):
        object.__setattr__(self, "scale", ScaleSource(self.scale))
        check_ranges(self)
        object.__setattr__(self, "road_window", int(self.road_window))
        object.__setattr__(self, "road_min_inliers", int(self.road_min_inliers))


def road_plane_steps(
    road_inv_d: np.ndarray, valid: np.ndarray, heights: np.ndarray, before: np.ndarray, window: int
) -> np.ndarray:
    """Step lengths (m) from the road-plane cue, causally. All (P,).

    A valid pair's step is its camera height × the median of the last ``window`` valid
    ``road_inv_d`` values (its own included; :meth:`RoadTracker.smooth`); an invalid pair keeps
    the previous pair's step,
    and takes ``before`` (e.g. mean speed × dt) until the first valid pair.
    """
    tracker = RoadTracker(step_window=window)  # the running median the model's road prior uses
    steps = np.empty(len(valid), np.float64)
    for i in range(len(valid)):
        recent, _ = tracker.smooth(float(road_inv_d[i]) if valid[i] else float("nan"), 0)
        steps[i] = float(before[i]) if not np.isfinite(recent) else float(heights[i]) * recent
    return steps


def tracked_road_steps(fused: np.ndarray, heights: np.ndarray, before: np.ndarray) -> np.ndarray:
    """Step lengths (m) from the fused road step (camera heights, 0 before the first road plane;
    :class:`pairvo.features.carried_scale.ScaleFilter`, already causal) × the camera heights, ``before``
    (e.g. mean speed × dt) until it starts. All (P,)."""
    return np.where(fused > 0, heights * fused, before).astype(np.float64)


class GeometricVO:
    """Essential-matrix VO with an external scale. ``predict`` → (P, 6) ``[t, rotvec]``."""

    config_cls = GeometricConfig

    def __init__(self, config: GeometricConfig | dict | None = None):
        self.config = config if isinstance(config, GeometricConfig) else options_config(GeometricConfig, config)
        self.mean_speed: float | None = None  # m/s over every training pair
        self.fit_summary: dict = {}

    @property
    def name(self) -> str:
        return NAMES[self.config.scale]

    @property
    def oracle(self) -> bool:
        return self.config.scale is ScaleSource.ORACLE

    @property
    def description(self) -> str:
        return DESCRIPTIONS[self.config.scale]

    def cost(self) -> dict:
        """The cost-table entry (keys as :meth:`DeepVO.cost`): the fitted scalars (the mean speed; the
        oracle uses none), no network (MACs None: the pose is the stored essential matrix)."""
        return {
            "parameters": 0 if self.oracle else 1,
            "macs_per_pair": None,
            "passes_per_pair": 1.0,
            "train_wall_time_s": self.fit_summary.get("wall_time_s"),
            "input": "the stored essential-matrix pose"
            + (", road-plane cue" if self.config.scale is ScaleSource.ROAD_PLANE else ""),
            "uses_feature_stage": True,
        }

    def fit(self, train: list[BaselineSequence], val: list[BaselineSequence]) -> GeometricVO:
        """The training split's mean speed (the only parameter; the oracle needs none, but keeps it)."""
        if not train:
            raise ValueError("the training split has no sequences")
        t_start = time.perf_counter()
        speeds = np.concatenate([gt_speeds(s.tensors) for s in train])
        speeds = speeds[np.isfinite(speeds)]
        if not len(speeds):
            raise ValueError("no training pair has a finite ground-truth speed")
        self.mean_speed = float(speeds.mean())
        self.fit_summary = {
            "train_pairs": int(len(speeds)),
            "mean_speed_mps": self.mean_speed,
            "train_sequences": [s.name for s in train],
            "wall_time_s": time.perf_counter() - t_start,
        }
        return self

    def step_lengths(self, seq: BaselineSequence) -> np.ndarray:
        """(P,) metres per pair from the scale source."""
        if self.oracle:
            return gt_step_lengths(seq.tensors)
        if self.mean_speed is None:
            raise ValueError(f"{self.name}: fit() before predict()")
        mean_steps = self.mean_speed * pair_dt(seq.tensors)
        if self.config.scale is ScaleSource.ROAD_PLANE:
            return road_plane_steps(*self.road_cue(seq), mean_steps, self.config.road_window)
        if self.config.scale is ScaleSource.ROAD_TRACKED:
            return tracked_road_steps(
                pair_column(seq.tensors, "road_step_fused"), seq.tensors.height_scale()[:, 0], mean_steps
            )
        return mean_steps

    def road_cue(self, seq: BaselineSequence) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tracked road-plane step (camera heights), ``valid`` and the camera heights (m), (P,) each."""
        inv_d = pair_column(seq.tensors, "road_step")
        n_inliers = np.rint(np.expm1(pair_column(seq.tensors, "log_n_road")))
        valid = (inv_d > 0) & (n_inliers >= self.config.road_min_inliers)
        return inv_d, valid, seq.tensors.height_scale()[:, 0]

    def predict(self, seq: BaselineSequence) -> np.ndarray:
        """(P, 6) float64 relative motions ``[t, rotvec]``."""
        rot, direction, ok = geometry_prior(seq.tensors)
        rot, direction = carry_forward(rot, direction, ok)
        return compose_motion(rot, direction, self.step_lengths(seq))

    def save(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        with atomic_dir(path) as tmp:
            write_json(
                tmp / "baseline.json",
                {"name": self.name, "config": self.config, "mean_speed": self.mean_speed, "fit": self.fit_summary},
            )
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> GeometricVO:
        path = Path(path)
        meta = read_json(path / "baseline.json", "baseline.json")
        obj = cls(meta["config"])
        check_saved(meta, obj.name, path / "baseline.json")
        obj.mean_speed = meta.get("mean_speed")
        obj.fit_summary = meta.get("fit", {})
        return obj
