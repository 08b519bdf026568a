"""Scale carried through tracked points: the three-view relative scale of consecutive steps, and
its fusion with the road cue.

A keypoint of frame t+1 is matched in pair t (t → t+1, as its second view) and in pair t+1
(t+1 → t+2, as its first): the feature stage detects each frame once, so the two rows carry the
same normalised coordinates, bit for bit. Triangulated in each pair, its depth in camera t+1 is
``z1`` (pair t, in units of step t) and ``z0`` (pair t+1, in units of step t+1); the same depth,
so ``step_{t+1} / step_t = z1 / z0``. The median of that ratio's log over the static points both
pairs keep (PSC inliers in both) is the *carried* scale of pair t+1; its uncertainty is the
spread of the logs over √count. It is precise from pair to pair (0.2–1.2 % on the real and
rendered clips), but its small biases add up along a run; the road cue is unbiased but noisy
(2–6 % per pair). :class:`ScaleFilter` fuses them causally in log step: the carried ratio
predicts, the road cue corrects (a one-dimensional Kalman filter), so the road anchors the scale
where it is seen and the carried scale bridges the pairs where it is missing, occluded or off.
Numbers: ``benchmarks/bench_road_bias.py``, features/README.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pairvo.core.geometry import rotvec_to_matrix
from pairvo.core.stats import median

from .two_view import triangulate_depths

#: fewer linked static points than this: no carried scale for the pair
MIN_LINKS = 8
#: points farther than this many steps say little about their depth
MAX_DEPTH_STEPS = 200.0
#: the road cue's uncertainty per pair in log step (its per-pair error on renders and real clips
#: is 2–6 %), and the carried ratio's extra uncertainty per pair beyond its own spread (its
#: biases); both chosen on renders (features/README.md, "Carried scale")
ROAD_SIGMA = 0.05
CARRY_SIGMA = 0.005
#: growth of the log-step uncertainty over a pair with no carried ratio (standstill, a failed pair)
GAP_SIGMA = 0.1
#: the carried ratio's bias per pair (log): its prior sigma, and its random walk per pair (it
#: changes with the street, slowly); see :class:`ScaleFilter`
BIAS_SIGMA = 0.005
BIAS_WALK = 0.0005


def point_keys(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(N,) int64 identity of the normalised points (x, y) (N,) each, as the pair table stores them
    (float32): two rows of one keypoint get the same key."""
    xy = np.ascontiguousarray(np.stack([np.asarray(x, np.float32), np.asarray(y, np.float32)], 1))
    return xy.view(np.int64)[:, 0]


@dataclass
class LinkedDepths:
    """One pair's static points as its successor sees them: ``keys`` (K,) of their second view
    (frame t+1) and ``z1`` (K,) their depth in camera t+1, in units of this pair's step."""

    keys: np.ndarray
    z1: np.ndarray


def pair_depths(
    m: dict[str, np.ndarray], rows: np.ndarray, e_r: np.ndarray, e_t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, LinkedDepths]:
    """The PSC inliers among the match ``rows`` of one pair with rotation vector ``e_r`` (3,) and
    unit direction ``e_t`` (3,) (``T_t⁻¹ T_{t+1}``) → (keys of their first view (K,), their depth
    z0 (K,) in camera t, the :class:`LinkedDepths` for the next pair), lengths in steps."""
    inl = rows[np.asarray(m["psc_inlier"], bool)[rows]]
    R = rotvec_to_matrix(np.asarray(e_r, np.float64)).T  # X1 = R X0 + t
    t = -R @ np.asarray(e_t, np.float64)
    x0 = np.stack([m["x0"][inl], m["y0"][inl]], 1).astype(np.float64)
    x1 = np.stack([m["x1"][inl], m["y1"][inl]], 1).astype(np.float64)
    z0, z1 = triangulate_depths(R, t, x0, x1)
    return (
        point_keys(m["x0"][inl], m["y0"][inl]),
        z0,
        LinkedDepths(point_keys(m["x1"][inl], m["y1"][inl]), z1),
    )


def carried_ratio(previous: LinkedDepths, keys0: np.ndarray, z0: np.ndarray) -> tuple[float, float, int]:
    """(log(step_{t+1} / step_t), its uncertainty, the linked points used): the median over the
    points of ``previous`` (pair t) that pair t+1 keeps (``keys0``, ``z0`` (K,), its first view);
    (NaN, NaN, n) with fewer than :data:`MIN_LINKS` points in front of both at a usable depth."""
    _, i_prev, i_cur = np.intersect1d(previous.keys, keys0, assume_unique=False, return_indices=True)
    za, zb = previous.z1[i_prev], z0[i_cur]
    good = (za > 0) & (zb > 0) & (za < MAX_DEPTH_STEPS) & (zb < MAX_DEPTH_STEPS)
    n = int(good.sum())
    if n < MIN_LINKS:
        return float("nan"), float("nan"), n
    logs = np.log(za[good] / zb[good])
    med = float(median(logs))
    return med, float(1.4826 * median(np.abs(logs - med)) / np.sqrt(n)), n


@dataclass
class ScaleFilter:
    """The causal fusion of the carried ratio and the road cue in log step (camera heights): a
    Kalman filter over the log step and the carried ratio's own bias per pair.

    The carried ratio is precise from pair to pair but can run biased along a street (+0.33 % per
    pair on the real KITTI 01 clip, +0.05 % on 06): a one-state filter turns such a bias into a
    steady error of bias / gain (+2 % on 01 against the road step's +1 %). So the state is the log
    step and that bias: the ratio predicts (less the bias), the road step corrects both.
    ``log_step`` and ``variance``: the log step and its variance (NaN before the first road step);
    ``bias`` the carried ratio's estimated bias per pair (log); ``previous``: the last pair's
    :class:`LinkedDepths` (None after a pair without a pose)."""

    log_step: float = float("nan")
    variance: float = float("nan")
    bias: float = 0.0
    #: the state's covariance (2, 2) over (log step, bias); None before the first road step
    covariance: np.ndarray | None = field(default=None, repr=False)
    previous: LinkedDepths | None = field(default=None, repr=False)

    def update(
        self, log_ratio: float, ratio_sigma: float, road_step: float, road_sigma: float = ROAD_SIGMA
    ) -> tuple[float, float]:
        """One pair: its carried log ratio and uncertainty (NaN: none) and its road step (camera
        heights; NaN: none) with its log uncertainty → (the fused step in camera heights, its log
        uncertainty); NaN before the first road step."""
        road_sigma = float(road_sigma) if np.isfinite(road_sigma) and road_sigma > 0 else ROAD_SIGMA
        P = self.covariance
        if P is not None:
            if np.isfinite(log_ratio):
                self.log_step += log_ratio - self.bias
                F = np.array([[1.0, -1.0], [0.0, 1.0]])
                P = F @ P @ F.T + np.diag([ratio_sigma**2 + CARRY_SIGMA**2, BIAS_WALK**2])
            else:
                P = P + np.diag([GAP_SIGMA**2, BIAS_WALK**2])
        if np.isfinite(road_step) and road_step > 0:
            z = float(np.log(road_step))
            if P is None:
                self.log_step, self.bias = z, 0.0
                P = np.diag([road_sigma**2, BIAS_SIGMA**2])
            else:
                gain = P[:, 0] / (P[0, 0] + road_sigma**2)
                innovation = z - self.log_step
                self.log_step += gain[0] * innovation
                self.bias += gain[1] * innovation  # gain[1] < 0: a road below the prediction raises the bias
                P = P - np.outer(gain, P[0])
        self.covariance = P
        if P is None:
            return float("nan"), float("nan")
        self.variance = float(P[0, 0])
        return float(np.exp(self.log_step)), float(np.sqrt(self.variance))


@dataclass
class CarriedScale:
    """Per pair (P,): ``log_ratio`` the carried log(step / previous step) and ``sigma`` its
    uncertainty (NaN: none), ``links`` the linked points behind it, ``fused`` the fused step
    (camera heights) and ``fused_sigma`` its log uncertainty (NaN before the first road step)."""

    log_ratio: np.ndarray
    sigma: np.ndarray
    links: np.ndarray
    fused: np.ndarray
    fused_sigma: np.ndarray


def carried_scale(
    m: dict[str, np.ndarray],
    pair_idx: np.ndarray,
    e_r: np.ndarray,
    e_t: np.ndarray,
    valid: np.ndarray,
    road_step: np.ndarray,
    scale_filter: ScaleFilter,
    road_sigma: np.ndarray | None = None,
) -> CarriedScale:
    """Pairs (P,) in order: match columns (M,) ``x0 y0 x1 y1 psc_inlier`` with ``pair_idx`` (M,),
    the poses ``e_r``, ``e_t`` (P, 3) and their validity ``valid`` (P,), the road cue's per-pair
    ``road_step`` (P,) with its log uncertainty ``road_sigma`` (P,; None: :data:`ROAD_SIGMA`) → their
    :class:`CarriedScale`, continuing ``scale_filter`` (streaming: one pair per call; offline: one
    filter spans the sequence)."""
    P = len(valid)
    nan = np.full(P, np.nan)
    out = CarriedScale(nan.copy(), nan.copy(), np.zeros(P, np.int64), nan.copy(), nan.copy())
    order = np.argsort(pair_idx, kind="stable")
    bounds = np.searchsorted(pair_idx[order], np.arange(P + 1))
    for p in range(P):
        if valid[p]:
            keys0, z0, linked = pair_depths(m, order[bounds[p] : bounds[p + 1]], e_r[p], e_t[p])
            if scale_filter.previous is not None:
                out.log_ratio[p], out.sigma[p], out.links[p] = carried_ratio(scale_filter.previous, keys0, z0)
            scale_filter.previous = linked
        else:
            scale_filter.previous = None
        sigma = ROAD_SIGMA if road_sigma is None else road_sigma[p]
        out.fused[p], out.fused_sigma[p] = scale_filter.update(out.log_ratio[p], out.sigma[p], road_step[p], sigma)
    return out
