"""Odometry metrics: the KITTI devkit segment errors, ATE with Umeyama alignment, RPE, speed, drift,
and the paper's per-pair figures (RMSE of translation in %, RMSE of rotation in °), also per
motion type (straight / turning pairs by the ground truth's yaw rate).

Pure numerics on (N, 4, 4) camera-to-world poses that are already associated one to one
(same N, pose i of the estimate belongs to pose i of the ground truth). No file I/O here.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import Enum

import numpy as np

from core.geometry import invert_pose, path_lengths, rotation_angle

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


def _check_pair(gt: np.ndarray, est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
    var_s = (xs**2).sum() / n
    cov = xd.T @ xs / n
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
    gt, est = _check_pair(gt, est)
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
    def of(cls, errors: np.ndarray) -> "ErrorStats":
        e = np.asarray(errors, dtype=np.float64)
        return cls(float(np.sqrt(np.mean(e**2))), float(e.mean()), float(np.median(e)),
                   float(e.std()), float(e.max()))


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


def kitti_segment_errors(gt: np.ndarray, est: np.ndarray, lengths=KITTI_LENGTHS,
                         step_frames: int = KITTI_STEP_FRAMES) -> KittiSegmentErrors | None:
    """The KITTI odometry devkit protocol (``evaluate_odometry.cpp``, ``calcSequenceErrors``).

    Segments start every ``step_frames`` frames; a segment of length L ends at the first frame
    whose ground-truth distance exceeds the start's by more than L. Errors are divided by L and
    averaged over all segments: ``t_err`` in %, ``r_err`` in °/100 m. Returns None when the
    path is too short for even the shortest segment.
    """
    gt, est = _check_pair(gt, est)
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
    return KittiSegmentErrors(float(t_errs.mean() * 100.0), float(np.degrees(r_errs.mean()) * 100.0),
                              int(len(t_errs)), per_length)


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
    n_pairs: int            # pairs in the set (the rotation figure's count)
    n_pairs_t: int          # of those, pairs long enough for the translation figure
    min_step_m: float = MIN_STEP_M


def pair_errors(gt: np.ndarray, est: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per consecutive pair ``T_i⁻¹ T_{i+1}``: the translation error ‖t_est − t_gt‖ (m), the rotation
    error angle(R_estᵀ R_gt) (degrees) and the true translation length ‖t_gt‖ (m). → three (N−1,).

    Relative motion needs no alignment; the estimate's scale is used as is (metric)."""
    gt, est = _check_pair(gt, est)
    i = np.arange(len(gt) - 1)
    # ‖R_gtᵀ (t_est − t_gt)‖ = ‖t_est − t_gt‖, angle(R_gtᵀ R_est) = angle(R_estᵀ R_gt)
    t_err, r_err = relative_errors(gt, est, i, i + 1)
    t_len = np.linalg.norm((invert_pose(gt[:-1]) @ gt[1:])[:, :3, 3], axis=1)
    return t_err, np.degrees(r_err), t_len


def paper_errors(gt: np.ndarray, est: np.ndarray, mask: np.ndarray | None = None,
                 min_step_m: float = MIN_STEP_M) -> PaperErrors:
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
    return PaperErrors(float(np.sqrt(np.mean(t_pct**2))) if t_pct.size else None,
                       float(np.sqrt(np.mean(r_err[sel]**2))) if sel.any() else None,
                       int(sel.sum()), int(long_enough.sum()), float(min_step_m))


def yaw_changes(poses: np.ndarray) -> np.ndarray:
    """Heading change (rad) of each consecutive pair: the rotation of ``T_i⁻¹ T_{i+1}`` about the
    camera's vertical axis (y, KITTI camera axes), ``atan2(R[0, 2], R[2, 2])``: the direction
    camera i+1 looks in, seen from camera i and projected onto its x–z plane. → (N−1,)."""
    R = (invert_pose(np.asarray(poses[:-1], np.float64)) @ np.asarray(poses[1:], np.float64))[:, :3, :3]
    return np.arctan2(R[:, 0, 2], R[:, 2, 2])


def turning_mask(gt: np.ndarray, timestamps: np.ndarray,
                 threshold_deg_s: float = TURN_THRESHOLD_DEG_S) -> np.ndarray:
    """Which consecutive pairs turn: |ground-truth yaw change| / dt above ``threshold_deg_s``
    (°/s); the others are straight. → (N−1,) bool."""
    dt = np.diff(np.asarray(timestamps, dtype=np.float64))
    if len(dt) != len(gt) - 1:
        raise ValueError(f"need {len(gt)} timestamps, got {len(dt) + 1}")
    if np.any(dt <= 0):
        raise ValueError("timestamps must be strictly increasing to compute yaw rates")
    return np.degrees(np.abs(yaw_changes(gt))) / dt > threshold_deg_s


def motion_subset_errors(gt: np.ndarray, est: np.ndarray, timestamps: np.ndarray,
                         threshold_deg_s: float = TURN_THRESHOLD_DEG_S,
                         min_step_m: float = MIN_STEP_M) -> dict[str, PaperErrors]:
    """:func:`paper_errors` on the straight and on the turning pairs (:func:`turning_mask`)."""
    turning = turning_mask(gt, timestamps, threshold_deg_s)
    return {"straight": paper_errors(gt, est, ~turning, min_step_m),
            "turning": paper_errors(gt, est, turning, min_step_m)}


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
            "motion_subsets": None if self.motion_subsets is None else {
                "turn_threshold_deg_s": self.turn_threshold_deg_s,
                **{k: asdict(v) for k, v in self.motion_subsets.items()}},
        }


def evaluate_poses(gt: np.ndarray, est: np.ndarray, alignment: Alignment | str = Alignment.NONE,
                   timestamps: np.ndarray | None = None, rpe_delta: float = 1.0,
                   rpe_unit: DeltaUnit | str = DeltaUnit.FRAMES,
                   turn_threshold_deg_s: float = TURN_THRESHOLD_DEG_S) -> TrajectoryMetrics:
    """All metrics for associated poses ``gt``, ``est`` (N, 4, 4).

    Position errors (ATE, ``drift_aligned_pct``, speed) use the estimate after ``alignment``;
    ``drift_pct`` never does: it is the final error of the estimate anchored at the first
    ground-truth pose (:func:`anchor_to_first`), unaligned. The KITTI segment errors and the
    RPE are relative, so SE(3) alignment leaves them unchanged and Sim(3) alignment enters only
    through its scale. The paper's figures (``paper``, and per motion type ``motion_subsets`` when
    ``timestamps`` are given) score the estimate as given: metric, never aligned.
    """
    gt, est = _check_pair(gt, est)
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
        motion_subsets=None if timestamps is None else motion_subset_errors(gt, est, timestamps,
                                                                           turn_threshold_deg_s),
        turn_threshold_deg_s=float(turn_threshold_deg_s),
    )

