"""Flow-speed regression (seed 000, "feature point regression" for the comma.ai speed challenge).

Per pair: corners (``cv2.goodFeaturesToTrack``) inside a road polygon (a lower-centre trapezoid,
fractions of the image), sparse pyramidal Lucas–Kanade flow to the next frame (kept where LK
succeeds and the backward track returns within ``fb_max_px``), each flow vector re-centred on the
principal point and normalised by its image position, the **median** over the pair's keypoints
as the single feature, speed = ``w · feature`` with one parameter ``w`` (least squares, no
intercept) fitted on the training split, then a trailing rolling mean over ``smooth_window`` pairs.

Our reading of "re-centring the flow vectors to the centre of the image and normalising their
length by the re-centred location" (``Normalisation``):

* ``radial`` (the paper, literally): ``|f| / |p₁ − c|``. For forward motion ``t_z`` this is
  ``t_z / Z`` of the point, so it still depends on how far the road points are.
* ``ground_plane`` (default): additionally × ``f_y / (y₀ − c_y)``. A road point at image row
  ``y₀`` below the principal point lies at depth ``Z = f_y h / (y₀ − c_y)`` (camera height ``h``),
  so the feature becomes ``t_z / h`` exactly for straight motion over flat ground; the fitted ``w``
  is then ≈ the camera height over dt. Points less than ``min_below_horizon_px`` below ``c_y`` are dropped.

The feature is divided by the pair's dt and multiplied by the camera height of the pair's
sequence (known at inference, as for every method here: a rendered sequence's own, the configured
one for real footage), so ``w`` is unitless (≈ 1) whatever the frame rate and the mount.
``derotate`` (our addition, off in the paper) first removes the flow a pure rotation by the stored
essential-matrix rotation would cause (``p₁ ≈ K Rᵀ K⁻¹ p₀``), since yaw flow does not scale with speed.

A pair with fewer than ``min_points`` good tracks has no feature: its raw speed is the previous
pair's (the training mean speed for the first). The trajectory is ``speed · dt`` along the stored
essential-matrix direction, with its rotation, flagged pairs carrying the previous ones as in
:mod:`.geometric`. Its speed MSE (m/s)² — the paper's score — is :meth:`FlowSpeedRegression.speed_mse`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import cv2
import numpy as np

from pairvo.core.atomic import atomic_dir
from pairvo.core.config import Range, check_ranges
from pairvo.core.errors import ConfigError, FieldError
from pairvo.core.geometry import rotvec_to_matrix

from .common import (
    BaselineSequence,
    carry_forward,
    check_saved,
    compose_motion,
    geometry_prior,
    gt_speeds,
    iter_frames,
    options_config,
    pair_dt,
    read_json,
    rolling_mean,
    sequence_intrinsics,
    write_json,
)


class Normalisation(str, Enum):
    RADIAL = "radial"
    GROUND_PLANE = "ground_plane"


#: a fraction of the image's width or height
Fraction = Annotated[float, Range(ge=0, le=1)]


@dataclass(frozen=True)
class FlowSpeedConfig:
    #: road polygon as (x, y) fractions of width and height, in order
    road_polygon: tuple[tuple[Fraction, Fraction], ...] = ((0.35, 0.62), (0.65, 0.62), (0.95, 0.98), (0.05, 0.98))
    normalisation: Normalisation = Normalisation.GROUND_PLANE
    derotate: bool = True
    max_corners: int = 300
    quality_level: float = 0.005
    min_distance: int = 5
    block_size: int = 7
    blur_ksize: int = 3  # Gaussian blur before detection and flow (the paper blurs); 0: none
    lk_win: int = 21
    lk_levels: int = 3
    fb_max_px: float = 1.0  # forward-backward consistency; <= 0 disables the check
    min_below_horizon_px: float = 4.0
    min_points: Annotated[int, Range(ge=1)] = 5
    smooth_window: Annotated[int, Range(ge=1)] = 5  # pairs in the trailing rolling mean (1: no smoothing)

    def __post_init__(self):
        object.__setattr__(self, "normalisation", Normalisation(self.normalisation))
        check_ranges(self)
        poly = np.asarray(self.road_polygon, dtype=np.float64)
        if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
            raise FieldError(
                "road_polygon", f"must be >= 3 [x, y] fractions in [0, 1], got {_listed(self.road_polygon)}"
            )
        object.__setattr__(self, "road_polygon", tuple(tuple(p) for p in poly.tolist()))


def _listed(value):
    """Tuples as lists, so a message shows the value as the YAML file wrote it."""
    return [_listed(v) for v in value] if isinstance(value, (list, tuple)) else value


def fit_no_intercept(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares ``w`` of ``y ≈ w · x`` (what ``LinearRegression(fit_intercept=False)`` fits)."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    keep = np.isfinite(x) & np.isfinite(y)
    den = float(x[keep] @ x[keep])
    if den <= 0:
        raise ValueError("no finite non-zero feature to fit the flow-speed regression on")
    return float(x[keep] @ y[keep]) / den


def road_mask(shape: tuple[int, int], polygon: Sequence[Sequence[float]]) -> np.ndarray:
    """(H, W) uint8 mask, 255 inside the polygon of (x, y) fractions."""
    h, w = shape
    pts = np.round(np.asarray(polygon) * [w - 1, h - 1]).astype(np.int32)
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [pts], 255)
    return mask


class FlowSpeedRegression:
    """Seed 000's single-feature speed regression + the stored essential-matrix rotation/direction."""

    oracle = False
    config_cls = FlowSpeedConfig

    def __init__(self, config: FlowSpeedConfig | dict | None = None):
        self.config = config if isinstance(config, FlowSpeedConfig) else options_config(FlowSpeedConfig, config)
        self.weight: float | None = None  # unitless (speed = weight · feature, feature in m/s)
        self.mean_speed: float | None = None  # fallback for a first pair without a feature
        self.fit_summary: dict = {}
        self._mask_cache: dict[tuple, np.ndarray] = {}

    name = "flow_speed"
    description = "seed 000: road-flow speed regression, E rotation and direction"

    def cost(self) -> dict:
        """The cost-table entry (keys as :meth:`DeepVO.cost`): two fitted scalars (the weight and the
        mean-speed fallback), no network (MACs None: the work is corner detection and LK flow)."""
        return {
            "parameters": 2,
            "macs_per_pair": None,
            "passes_per_pair": 1.0,
            "train_wall_time_s": self.fit_summary.get("wall_time_s"),
            "input": "the road-mask LK flow of a frame pair, the stored essential-matrix pose",
            "uses_feature_stage": True,
        }

    # ---------------------------------------------------------------- the feature
    def _mask(self, shape: tuple[int, int]) -> np.ndarray:
        if shape not in self._mask_cache:
            self._mask_cache[shape] = road_mask(shape, self.config.road_polygon)
        return self._mask_cache[shape]

    def pair_feature(self, img0: np.ndarray, img1: np.ndarray, K: np.ndarray, rotvec: np.ndarray | None) -> float:
        """Median normalised flow of one pair (per frame, not yet per second); NaN without enough tracks."""
        c = self.config
        if c.blur_ksize > 1:
            k = c.blur_ksize | 1
            img0, img1 = cv2.GaussianBlur(img0, (k, k), 0), cv2.GaussianBlur(img1, (k, k), 0)
        p0 = cv2.goodFeaturesToTrack(
            img0, c.max_corners, c.quality_level, c.min_distance, mask=self._mask(img0.shape), blockSize=c.block_size
        )
        if p0 is None or len(p0) < c.min_points:
            return float("nan")
        lk: dict[str, Any] = dict(
            winSize=(c.lk_win, c.lk_win),
            maxLevel=c.lk_levels,
            criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01),
        )
        p1, st, _ = cv2.calcOpticalFlowPyrLK(img0, img1, p0, None, **lk)
        good = st[:, 0] == 1
        if c.fb_max_px > 0:
            back, st_b, _ = cv2.calcOpticalFlowPyrLK(img1, img0, p1, None, **lk)
            good &= (st_b[:, 0] == 1) & (np.linalg.norm((back - p0)[:, 0], axis=1) < c.fb_max_px)
        p0, p1 = p0[good, 0].astype(np.float64), p1[good, 0].astype(np.float64)
        cx, cy, fy = K[0, 2], K[1, 2], K[1, 1]
        if c.normalisation is Normalisation.GROUND_PLANE:
            below = p0[:, 1] - cy >= c.min_below_horizon_px
            p0, p1 = p0[below], p1[below]
        if len(p0) < c.min_points:
            return float("nan")
        start = p0
        if c.derotate and rotvec is not None:
            # where each point would be after the rotation alone: x₁ ~ K Rᵀ K⁻¹ x₀
            H = K @ rotvec_to_matrix(rotvec).T @ np.linalg.inv(K)
            start = cv2.perspectiveTransform(p0[None], H)[0]
        flow = np.linalg.norm(p1 - start, axis=1)
        radius = np.maximum(np.linalg.norm(p1 - [cx, cy], axis=1), 1.0)
        values = flow / radius
        if c.normalisation is Normalisation.GROUND_PLANE:
            values = values * fy / (p0[:, 1] - cy)
        return float(np.median(values))

    def features(self, seq: BaselineSequence) -> np.ndarray:
        """(P,) per-second feature of each pair (NaN where there is none); each frame decoded once."""
        K = sequence_intrinsics(seq).K
        rot, _, ok = geometry_prior(seq.tensors)
        dt = pair_dt(seq.tensors)
        out = np.full(len(seq), np.nan)
        prev = None
        for i, img in enumerate(iter_frames(seq)):
            if i > 0 and prev is not None and img is not None:
                if img.shape != prev.shape:
                    raise ConfigError(f"{seq.name}: frame {i} is {img.shape}, frame {i - 1} {prev.shape}")
                r = rot[i - 1] if ok[i - 1] else None
                out[i - 1] = self.pair_feature(prev, img, K, r) / dt[i - 1]
            prev = img
        return out

    # ---------------------------------------------------------------- fit / predict
    def fit(self, train: list[BaselineSequence], val: list[BaselineSequence]) -> FlowSpeedRegression:
        """Fit ``w`` on every training pair with a feature; record train and val speed MSE."""
        if not train:
            raise ValueError("the training split has no sequences")
        t_start = time.perf_counter()
        feats = [self.height_features(s) for s in train]
        x = np.concatenate(feats)
        y = np.concatenate([gt_speeds(s.tensors) for s in train])
        self.weight = fit_no_intercept(x, y)
        self.mean_speed = float(np.nanmean(y))
        self.fit_summary = {
            "weight": self.weight,
            "train_pairs": int(np.isfinite(x).sum()),
            "train_pairs_without_feature": int((~np.isfinite(x)).sum()),
            "mean_speed_mps": self.mean_speed,
            "train_sequences": [s.name for s in train],
            "train_speed_mse": self._pooled_mse(train, feats),
            "val_speed_mse": self.speed_mse_many(val) if val else None,
        }
        self.fit_summary["wall_time_s"] = time.perf_counter() - t_start
        return self

    def _pooled_mse(self, seqs: list[BaselineSequence], feats: list[np.ndarray]) -> float:
        errs = np.concatenate([self._speeds_from_features(f) - gt_speeds(s.tensors) for s, f in zip(seqs, feats)])
        return float(np.nanmean(errs**2))

    def _speeds_from_features(self, feats: np.ndarray) -> np.ndarray:
        if self.weight is None:
            raise ValueError(f"{self.name}: fit() before predict()")
        raw = self.weight * feats
        last = self.mean_speed
        for i in range(len(raw)):  # no feature: constant velocity
            if np.isfinite(raw[i]):
                last = raw[i]
            else:
                raw[i] = last
        return rolling_mean(raw, self.config.smooth_window)

    def height_features(self, seq: BaselineSequence) -> np.ndarray:
        """(P,) :meth:`features` × the pairs' camera heights (m): m/s up to the one parameter."""
        return self.features(seq) * seq.tensors.height_scale()[:, 0]

    def predict_speed(self, seq: BaselineSequence) -> np.ndarray:
        """(P,) smoothed speed of each pair, m/s."""
        return self._speeds_from_features(self.height_features(seq))

    def predict(self, seq: BaselineSequence) -> np.ndarray:
        """(P, 6) float64 relative motions: speed · dt along the stored direction, stored rotation."""
        return self.motion_from_speed(seq, self.predict_speed(seq))

    @staticmethod
    def motion_from_speed(seq: BaselineSequence, speed: np.ndarray) -> np.ndarray:
        rot, direction, ok = geometry_prior(seq.tensors)
        rot, direction = carry_forward(rot, direction, ok)
        return compose_motion(rot, direction, speed * pair_dt(seq.tensors))

    def speed_mse(self, seq: BaselineSequence, speed: np.ndarray | None = None) -> float:
        """Mean squared error of the smoothed speed against the ground truth, (m/s)²."""
        speed = self.predict_speed(seq) if speed is None else speed
        err = speed - gt_speeds(seq.tensors)
        return float(np.nanmean(err**2))

    def speed_mse_many(self, seqs: list[BaselineSequence]) -> float:
        """Pooled over every pair of ``seqs`` (the paper's train / val MSE)."""
        return self._pooled_mse(seqs, [self.height_features(s) for s in seqs])

    # ---------------------------------------------------------------- persistence
    def save(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        with atomic_dir(path) as tmp:
            write_json(
                tmp / "baseline.json",
                {
                    "name": self.name,
                    "config": self.config,
                    "weight": self.weight,
                    "mean_speed": self.mean_speed,
                    "fit": self.fit_summary,
                },
            )
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> FlowSpeedRegression:
        path = Path(path)
        meta = read_json(path / "baseline.json", "baseline.json")
        check_saved(meta, cls.name, path / "baseline.json")
        obj = cls(meta["config"])
        obj.weight, obj.mean_speed, obj.fit_summary = meta.get("weight"), meta.get("mean_speed"), meta.get("fit", {})
        return obj
