"""One estimate against its ground truth: every metric ``evaluate-trajectory`` reports, as one
result object (:class:`TrajectoryMetrics`). The metrics themselves are in :mod:`pairvo.core.metrics`."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from pairvo.core.geometry import path_lengths
from pairvo.core.metrics import (
    TURN_THRESHOLD_DEG_S,
    Alignment,
    DeltaUnit,
    ErrorStats,
    KittiSegmentErrors,
    PaperErrors,
    align,
    ate_errors,
    check_pair,
    final_drift_pct,
    kitti_segment_errors,
    motion_subset_errors,
    paper_errors,
    relative_errors,
    rpe_pairs,
    speed_rmse,
)


@dataclass
class TrajectoryMetrics:
    """Everything ``evaluate-trajectory`` reports for one estimate against its ground truth."""

    n_poses: int
    aligned: str
    scale: float
    path_length_m: float
    ate: ErrorStats
    rpe_trans: ErrorStats
    rpe_rot_deg: ErrorStats
    rpe_delta: float
    rpe_unit: str
    kitti: KittiSegmentErrors | None
    #: final position error, % of the GT path length, of the estimate anchored at the first GT
    #: pose and otherwise unaligned (see :func:`final_drift_pct`)
    drift_pct: float
    speed_rmse_mps: float | None
    #: the same after the ``aligned`` Umeyama alignment (hides drift the alignment absorbs)
    drift_aligned_pct: float = float("nan")
    #: the paper's per-pair figures on the estimate as given (never aligned; :func:`paper_errors`)
    paper: PaperErrors | None = None
    #: the same on the straight and turning pairs (needs timestamps; :func:`motion_subset_errors`)
    motion_subsets: dict | None = None
    turn_threshold_deg_s: float = TURN_THRESHOLD_DEG_S

    def to_dict(self) -> dict:
        """Flat JSON-ready dict: the headline keys first, then the detailed stats."""
        return {
            "t_err_pct": None if self.kitti is None else self.kitti.t_err_pct,
            "r_err_deg_per_100m": None if self.kitti is None else self.kitti.r_err_deg_per_100m,
            "t_rmse_pct": None if self.paper is None else self.paper.t_rmse_pct,
            "r_rmse_deg": None if self.paper is None else self.paper.r_rmse_deg,
            "ate_rmse_m": self.ate.rmse,
            "rpe_trans_m": self.rpe_trans.rmse,
            "rpe_rot_deg": self.rpe_rot_deg.rmse,
            "drift_pct": self.drift_pct,
            "drift_aligned_pct": self.drift_aligned_pct,
            "speed_rmse_mps": self.speed_rmse_mps,
            "n_poses": self.n_poses,
            "aligned": self.aligned,
            "scale": self.scale,
            "path_length_m": self.path_length_m,
            "rpe_delta": self.rpe_delta,
            "rpe_unit": self.rpe_unit,
            "ate": asdict(self.ate),
            "rpe_trans": asdict(self.rpe_trans),
            "rpe_rot_deg_stats": asdict(self.rpe_rot_deg),
            "kitti_segments": None if self.kitti is None else asdict(self.kitti),
            "paper": None if self.paper is None else asdict(self.paper),
            "motion_subsets": None
            if self.motion_subsets is None
            else {
                "turn_threshold_deg_s": self.turn_threshold_deg_s,
                **{k: asdict(v) for k, v in self.motion_subsets.items()},
            },
        }


def evaluate_poses(
    gt: np.ndarray,
    est: np.ndarray,
    alignment: Alignment | str = Alignment.NONE,
    timestamps: np.ndarray | None = None,
    rpe_delta: float = 1.0,
    rpe_unit: DeltaUnit | str = DeltaUnit.FRAMES,
    turn_threshold_deg_s: float = TURN_THRESHOLD_DEG_S,
) -> TrajectoryMetrics:
    """All metrics for associated poses ``gt``, ``est`` (N, 4, 4).

    Position errors (ATE, ``drift_aligned_pct``, speed) use the estimate after ``alignment``;
    ``drift_pct`` never does: it is the final error of the estimate anchored at the first
    ground-truth pose (:func:`anchor_to_first`), unaligned. The KITTI segment errors and the
    RPE are relative, so SE(3) alignment leaves them unchanged and Sim(3) alignment enters only
    through its scale. The paper's figures (``paper``, and per motion type ``motion_subsets`` when
    ``timestamps`` are given) score the estimate as given: metric, never aligned.
    """
    gt, est = check_pair(gt, est)
    alignment = Alignment(alignment)
    aligned_est, sim = align(gt, est, alignment)
    i, j = rpe_pairs(gt, rpe_delta, rpe_unit)
    if len(i) == 0:
        raise ValueError(f"no RPE pairs {rpe_delta} {DeltaUnit(rpe_unit).value} apart in {len(gt)} poses")
    rpe_t, rpe_r = relative_errors(gt, aligned_est, i, j)
    return TrajectoryMetrics(
        n_poses=len(gt),
        aligned=alignment.value,
        scale=sim.scale,
        path_length_m=float(path_lengths(gt)[-1]),
        ate=ErrorStats.of(ate_errors(gt, aligned_est)),
        rpe_trans=ErrorStats.of(rpe_t),
        rpe_rot_deg=ErrorStats.of(np.degrees(rpe_r)),
        rpe_delta=float(rpe_delta),
        rpe_unit=DeltaUnit(rpe_unit).value,
        kitti=kitti_segment_errors(gt, aligned_est),
        drift_pct=final_drift_pct(gt, est, anchored=True),
        speed_rmse_mps=None if timestamps is None else speed_rmse(gt, aligned_est, timestamps),
        drift_aligned_pct=final_drift_pct(gt, aligned_est, anchored=False),
        paper=paper_errors(gt, est),
        motion_subsets=None if timestamps is None else motion_subset_errors(gt, est, timestamps, turn_threshold_deg_s),
        turn_threshold_deg_s=float(turn_threshold_deg_s),
    )
