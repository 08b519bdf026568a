"""Odometry metrics: the KITTI devkit segment errors, ATE with Umeyama alignment, RPE, speed, drift,
and the paper's per-pair figures (RMSE of translation in %, RMSE of rotation in °), also per
motion type (straight / turning pairs by the ground truth's yaw rate).

Pure numerics on (N, 4, 4) camera-to-world poses that are already associated one to one
(same N, pose i of the estimate belongs to pose i of the ground truth). No file I/O here.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from pairvo.core.geometry import invert_pose, path_lengths, rotation_angle

#: KITTI devkit segment lengths (m) and the stride between segment start frames.
KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
KITTI_STEP_FRAMES = 10


class Alignment(str, Enum):
    """How the estimate is aligned to the ground truth before position errors."""

    NONE = "none"
    SE3 = "se3"
    SIM3 = "sim3"


class DeltaUnit(str, Enum):
    """How far apart the two poses of an RPE pair are."""

    FRAMES = "frames"
    METERS = "meters"


def check_pair(gt: np.ndarray, est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    gt, est = np.asarray(gt, dtype=np.float64), np.asarray(est, dtype=np.float64)
    if gt.shape != est.shape or gt.ndim != 3 or gt.shape[1:] != (4, 4):
        raise ValueError(f"need two associated (N, 4, 4) pose arrays, got {gt.shape} and {est.shape}")
    if len(gt) < 2:
        raise ValueError("need at least 2 associated poses")
    return gt, est


@dataclass
class Similarity:
    """``x ↦ scale · R · x + t``."""

    rotation: np.ndarray
    translation: np.ndarray
    scale: float = 1.0

    def apply(self, poses: np.ndarray) -> np.ndarray:
        """Apply to camera-to-world poses (N, 4, 4): positions are mapped, orientations rotated."""
        out = np.array(poses, dtype=np.float64, copy=True)
        out[:, :3, 3] = self.scale * out[:, :3, 3] @ self.rotation.T + self.translation
        out[:, :3, :3] = self.rotation @ out[:, :3, :3]
        return out


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool) -> Similarity:
    """Least-squares similarity (Umeyama 1991) with ``dst ≈ s·R·src + t``. ``src, dst``: (N, 3)."""
    src, dst = np.asarray(src, dtype=np.float64), np.asarray(dst, dtype=np.float64)
    n = len(src)
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is refused just below, not warned
        var_s = (xs**2).sum() / n
        cov = xd.T @ xs / n
    if not (np.isfinite(var_s) and np.isfinite(cov).all() and np.isfinite(xd).all()):
        raise ValueError("positions too large to align (their squares overflow): implausible coordinates")
    U, d, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    if with_scale:
        if var_s <= 0:
            raise ValueError("cannot estimate scale: the estimated positions are all identical")
        s = float(np.trace(np.diag(d) @ S) / var_s)
    else:
        s = 1.0
    return Similarity(R, mu_d - s * R @ mu_s, s)


def align(gt: np.ndarray, est: np.ndarray, mode: Alignment | str) -> tuple[np.ndarray, Similarity]:
    """Align ``est`` to ``gt`` on positions. Returns the aligned estimate and the transform."""
    mode = Alignment(mode)
    gt, est = check_pair(gt, est)
    if mode is Alignment.NONE:
        return est.copy(), Similarity(np.eye(3), np.zeros(3), 1.0)
    sim = umeyama(est[:, :3, 3], gt[:, :3, 3], with_scale=mode is Alignment.SIM3)
    return sim.apply(est), sim


@dataclass
class ErrorStats:
    rmse: float
    mean: float
    median: float
    std: float
    max: float

    @classmethod
    def of(cls, errors: np.ndarray) -> ErrorStats:
        e = np.asarray(errors, dtype=np.float64)
        return cls(float(np.sqrt(np.mean(e**2))), float(e.mean()), float(np.median(e)), float(e.std()), float(e.max()))


def ate_errors(gt: np.ndarray, aligned_est: np.ndarray) -> np.ndarray:
    """Per-pose position error (m) of an already aligned estimate. → (N,)."""
    return np.linalg.norm(np.asarray(gt)[:, :3, 3] - np.asarray(aligned_est)[:, :3, 3], axis=1)


def rpe_pairs(gt: np.ndarray, delta: float, unit: DeltaUnit | str) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) of the RPE: ``j = i + delta`` frames, or the first frame at least
    ``delta`` metres further along the ground-truth path."""
    unit = DeltaUnit(unit)
    n = len(gt)
    if unit is DeltaUnit.FRAMES:
        step = int(delta)
        if step < 1:
            raise ValueError(f"RPE delta must be >= 1 frame, got {delta}")
        i = np.arange(0, n - step)
        return i, i + step
    if delta <= 0:
        raise ValueError(f"RPE delta must be > 0 m, got {delta}")
    dist = path_lengths(gt)
    j = np.searchsorted(dist, dist + delta, side="left")
    ok = j < n
    return np.nonzero(ok)[0], j[ok]


def relative_errors(gt: np.ndarray, est: np.ndarray, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation (m) and rotation (rad) of ``(gt_i⁻¹ gt_j)⁻¹ (est_i⁻¹ est_j)`` per pair."""
    d_gt = invert_pose(gt[i]) @ gt[j]
    d_est = invert_pose(est[i]) @ est[j]
    E = invert_pose(d_gt) @ d_est
    return np.linalg.norm(E[:, :3, 3], axis=1), rotation_angle(E[:, :3, :3])


@dataclass
class KittiSegmentErrors:
    """The KITTI devkit's averages over all segments, and per segment length."""

    t_err_pct: float
    r_err_deg_per_100m: float
    n_segments: int
    per_length: dict = field(default_factory=dict)  # length (m) → {"t_err_pct", "r_err_deg_per_100m", "n"}


def kitti_segment_errors(
    gt: np.ndarray, est: np.ndarray, lengths=KITTI_LENGTHS, step_frames: int = KITTI_STEP_FRAMES
) -> KittiSegmentErrors | None:
    """The KITTI odometry devkit protocol (``evaluate_odometry.cpp``, ``calcSequenceErrors``).

    Segments start every ``step_frames`` frames; a segment of length L ends at the first frame
    whose ground-truth distance exceeds the start's by more than L. Errors are divided by L and
    averaged over all segments: ``t_err`` in %, ``r_err`` in °/100 m. Returns None when the
    path is too short for even the shortest segment.
    """
    gt, est = check_pair(gt, est)
    dist = path_lengths(gt)
    starts = np.arange(0, len(gt), step_frames)
    lengths_arr = np.asarray(lengths, dtype=np.float64)
    firsts = np.repeat(starts, len(lengths_arr))
    lens = np.tile(lengths_arr, len(starts))
    # dist is non-decreasing: side="right" finds the first frame with dist > start + L.
    lasts = np.searchsorted(dist, dist[firsts] + lens, side="right")
    ok = lasts < len(gt)
    firsts, lasts, lens = firsts[ok], lasts[ok], lens[ok]
    if firsts.size == 0:
        return None
    # The devkit scores inverse(Δest)·Δgt; relative_errors scores its inverse, which has the
    # same translation norm and the same rotation angle.
    t_abs, r_abs = relative_errors(gt, est, firsts, lasts)
    t_errs, r_errs = t_abs / lens, r_abs / lens
    per_length = {}
    for length in lengths:
        sel = lens == length
        if np.any(sel):
            per_length[float(length)] = {
                "t_err_pct": float(t_errs[sel].mean() * 100.0),
                "r_err_deg_per_100m": float(np.degrees(r_errs[sel].mean()) * 100.0),
                "n": int(sel.sum()),
            }
    return KittiSegmentErrors(
        float(t_errs.mean() * 100.0), float(np.degrees(r_errs.mean()) * 100.0), int(len(t_errs)), per_length
    )


def step_speeds(poses: np.ndarray, timestamps: np.ndarray) -> np.ndarray:
    """Speed (m/s) of each step between consecutive poses. → (N−1,)."""
    dt = np.diff(np.asarray(timestamps, dtype=np.float64))
    if np.any(dt <= 0):
        raise ValueError("timestamps must be strictly increasing to compute speeds")
    return np.linalg.norm(np.diff(np.asarray(poses)[:, :3, 3], axis=0), axis=1) / dt


def speed_rmse(gt: np.ndarray, est: np.ndarray, timestamps: np.ndarray) -> float:
    """RMSE (m/s) between ground-truth and estimated per-step speeds."""
    return float(np.sqrt(np.mean((step_speeds(gt, timestamps) - step_speeds(est, timestamps)) ** 2)))


def anchor_to_first(gt: np.ndarray, est: np.ndarray) -> np.ndarray:
    """The estimate re-expressed so its first pose is the ground truth's: ``gt_0 · est_0⁻¹ · est_i``.

    A rigid change of the estimate's world frame, fixed by the first pose alone (no fit to the
    rest of the path), so it removes only where and how the estimate started, never its drift.
    """
    gt, est = np.asarray(gt, dtype=np.float64), np.asarray(est, dtype=np.float64)
    return gt[0] @ invert_pose(est[0]) @ est


def final_drift_pct(gt: np.ndarray, est: np.ndarray, anchored: bool = True) -> float:
    """Final position error as % of the ground-truth distance travelled (its path length).

    With ``anchored`` (the default, the figure called *drift* everywhere) the estimate is first
    re-expressed from the ground truth's first pose (:func:`anchor_to_first`), with no other
    alignment; ``anchored=False`` takes ``est`` as given (e.g. an already aligned estimate).
    """
    gt, est = np.asarray(gt, dtype=np.float64), np.asarray(est, dtype=np.float64)
    travelled = path_lengths(gt)[-1]
    if travelled <= 0:
        return float("nan")
    if anchored:
        est = anchor_to_first(gt, est)
    return float(np.linalg.norm(gt[-1, :3, 3] - est[-1, :3, 3]) / travelled * 100.0)


#: pairs whose true translation is shorter than this (m) are left out of the paper's translation
#: figure (an error relative to an almost-zero step is meaningless): 5 cm, i.e. 0.5 m/s at 10 Hz
MIN_STEP_M = 0.05
#: default yaw-rate threshold (°/s) above which a pair counts as turning (configs/report.yaml's
#: ``turn_threshold_deg_s``): above the ground truth's per-pair yaw noise on straight roads
#: (KITTI 04: 99th percentile 1.1 °/s; the 06 clip: at most 1.0 °/s), below a gentle curve
TURN_THRESHOLD_DEG_S = 2.0
#: the motion-type subsets, in table order
MOTION_TYPES = ("straight", "turning")


@dataclass
class PaperErrors:
    """The paper's two figures over a set of consecutive pairs (see :func:`paper_errors`)."""

    #: RMSE over pairs of 100 · ‖t_est − t_gt‖ / ‖t_gt‖ (pairs with ‖t_gt‖ ≥ ``min_step_m``)
    t_rmse_pct: float | None
    #: RMSE over pairs of angle(R_estᵀ R_gt) in degrees
    r_rmse_deg: float | None
    n_pairs: int  # pairs in the set (the rotation figure's count)
    n_pairs_t: int  # of those, pairs long enough for the translation figure
    min_step_m: float = MIN_STEP_M


def pair_errors(gt: np.ndarray, est: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per consecutive pair ``T_i⁻¹ T_{i+1}``: the translation error ‖t_est − t_gt‖ (m), the rotation
    error angle(R_estᵀ R_gt) (degrees) and the true translation length ‖t_gt‖ (m). → three (N−1,).

    Relative motion needs no alignment; the estimate's scale is used as is (metric)."""
    gt, est = check_pair(gt, est)
    i = np.arange(len(gt) - 1)
    # ‖R_gtᵀ (t_est − t_gt)‖ = ‖t_est − t_gt‖, angle(R_gtᵀ R_est) = angle(R_estᵀ R_gt)
    t_err, r_err = relative_errors(gt, est, i, i + 1)
    t_len = np.linalg.norm((invert_pose(gt[:-1]) @ gt[1:])[:, :3, 3], axis=1)
    return t_err, np.degrees(r_err), t_len


def paper_errors(
    gt: np.ndarray, est: np.ndarray, mask: np.ndarray | None = None, min_step_m: float = MIN_STEP_M
) -> PaperErrors:
    """The paper's figures on the consecutive pairs of associated poses ``gt``, ``est`` (N, 4, 4),
    or on the pairs ``mask`` (N−1,) selects.

    * translation [%]: RMSE over pairs of ``100 · ‖t_est − t_gt‖ / ‖t_gt‖``, the translations of
      ``T_i⁻¹ T_{i+1}``; pairs with ``‖t_gt‖ < min_step_m`` are skipped (None when none is left);
    * rotation [°]: RMSE over pairs of the angle of ``R_estᵀ R_gt`` (None for an empty set).

    No alignment (relative motion) and the estimate's scale as is: a metric figure."""
    t_err, r_err, t_len = pair_errors(gt, est)
    sel = np.ones(len(t_err), bool) if mask is None else np.asarray(mask, bool)
    if sel.shape != t_err.shape:
        raise ValueError(f"need a mask of {len(t_err)} pairs, got {sel.shape}")
    long_enough = sel & (t_len >= min_step_m)
    t_pct = 100.0 * t_err[long_enough] / t_len[long_enough]
    return PaperErrors(
        float(np.sqrt(np.mean(t_pct**2))) if t_pct.size else None,
        float(np.sqrt(np.mean(r_err[sel] ** 2))) if sel.any() else None,
        int(sel.sum()),
        int(long_enough.sum()),
        float(min_step_m),
    )


def yaw_changes(poses: np.ndarray) -> np.ndarray:
    """Heading change (rad) of each consecutive pair: the rotation of ``T_i⁻¹ T_{i+1}`` about the
    camera's vertical axis (y, KITTI camera axes), ``atan2(R[0, 2], R[2, 2])``: the direction
    camera i+1 looks in, seen from camera i and projected onto its x–z plane. → (N−1,)."""
    R = (invert_pose(np.asarray(poses[:-1], np.float64)) @ np.asarray(poses[1:], np.float64))[:, :3, :3]
    return np.arctan2(R[:, 0, 2], R[:, 2, 2])


def turning_mask(gt: np.ndarray, timestamps: np.ndarray, threshold_deg_s: float = TURN_THRESHOLD_DEG_S) -> np.ndarray:
    """Which consecutive pairs turn: |ground-truth yaw change| / dt above ``threshold_deg_s``
    (°/s); the others are straight. → (N−1,) bool."""
    dt = np.diff(np.asarray(timestamps, dtype=np.float64))
    if len(dt) != len(gt) - 1:
        raise ValueError(f"need {len(gt)} timestamps, got {len(dt) + 1}")
    if np.any(dt <= 0):
        raise ValueError("timestamps must be strictly increasing to compute yaw rates")
    return np.degrees(np.abs(yaw_changes(gt))) / dt > threshold_deg_s


def motion_subset_errors(
    gt: np.ndarray,
    est: np.ndarray,
    timestamps: np.ndarray,
    threshold_deg_s: float = TURN_THRESHOLD_DEG_S,
    min_step_m: float = MIN_STEP_M,
) -> dict[str, PaperErrors]:
    """:func:`paper_errors` on the straight and on the turning pairs (:func:`turning_mask`)."""
    turning = turning_mask(gt, timestamps, threshold_deg_s)
    return {
        "straight": paper_errors(gt, est, ~turning, min_step_m),
        "turning": paper_errors(gt, est, turning, min_step_m),
    }


def finite_or_none(value: Any, where: str = "") -> tuple[Any, list[str]]:
    """``value`` (nested dicts, lists, numbers) with every NaN or infinity replaced by None, and the
    dotted keys of those replaced: JSON has no NaN or Infinity, and a reader of bare ``NaN`` fails."""
    if isinstance(value, float) and not math.isfinite(value):
        return None, [where]
    if isinstance(value, dict):
        out, bad = {}, []
        for k, v in value.items():
            out[k], b = finite_or_none(v, f"{where}.{k}" if where else str(k))
            bad += b
        return out, bad
    if isinstance(value, (list, tuple)):
        pairs = [finite_or_none(v, f"{where}[{i}]") for i, v in enumerate(value)]
        return [v for v, _ in pairs], [b for _, bs in pairs for b in bs]
    return value, []


def finite_json(record: dict[str, Any], indent: int | None = 2) -> str:
    """``record`` as JSON text that is JSON: a value that is not a finite number is ``null``, and
    ``non_finite`` lists those keys (absent when there are none); a warning names them. Python's
    ``json.dumps`` would write bare ``NaN`` / ``Infinity``, which other readers refuse."""
    clean, non_finite = finite_or_none(record)
    if non_finite:
        logging.getLogger("pairvo").warning("not a finite number, written as null: %s", ", ".join(non_finite))
        clean["non_finite"] = non_finite
    return json.dumps(clean, indent=indent, allow_nan=False, default=str)
