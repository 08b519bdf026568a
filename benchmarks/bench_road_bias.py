"""Road-plane cue bias breakdown: which cause explains how much of the step's shortfall, on real KITTI.

Writes benchmarks/results/road_bias.json. Measurement only: nothing here changes pairvo.

For the real KITTI 06 and 01 clips (51 frames each, ground truth in poses.txt) at half size
(613×185 / 620×188, the model's resolution) and at the recorded size, every pair is streamed once
through the feature stage (``benchmarks.common.stream_pairs``, the ``sift`` preset). The ratio is
the cue's step (1.65 m × step in camera heights) over the true step, at two stages:

- **pair**: the pair's own plane fit (``road_inv_d``, before tracking), and
- **rule**: the road-plane rule of 2026-12-17, whose bias this breakdown is of (``ground_plane``
  then): each pair's inliers refitted with the causal 100-pair median normal, then the median of
  the last 5 steps (``bench_road_cue.before_cue``; the cue of today is ``bench_road_cue``'s).

Each ablation re-computes both with ONE candidate cause removed, using ground truth where needed
(an oracle), on the same PSC inliers and seeds (``fit_road_plane`` on them reproduces the stored
fit to 1e-14), and reports per clip the median ratio, the median |ratio − 1| per pair, and the
*share* of the baseline's bias it removes, ``(ratio − base) / (1 − base)`` with ``base`` the
baseline's median over the same pairs (1: all of it, > 1: overshoots, < 0: worse; null where
that baseline is within 2 % of 1). The causes:

- (a) the normal: the refit with a fixed normal (``inv_d_for_normal`` on the pair's moments):
  the run's median normal (non-causal; all pairs, and the pairs with at least the median inlier
  count), the pair's own normal with its component along the true motion direction removed (a
  car's camera moves parallel to the road under it: the pitch from the truth, the roll from the
  fit), the run's median of those (the *mount normal*) made perpendicular to each pair's true
  motion, the pair's own normal made perpendicular to the E direction instead (no oracle), and, where the car
  turns (> 1° per pair), the true rotation axis (the normal of the plane the car drives on);
- the pose: the fit with the true rotation and translation direction instead of the E pose;
- (b) non-road points: a tighter / looser inlier band (``tol_px``), a narrower ROI (|x| < 0.25);
- (d) the slope / crest ahead: points nearer / farther than 10.5 m only (the road inliers' median
  depth; depth from the E triangulation × the true step), with their own normal and with the
  mount normal (so that only the distance is fitted), and the *road-ahead oracle*: the true
  distance from the camera to the plane of the road under the camera's next positions across the
  pair's road-inlier depths (from the future poses, the mount normal of the previous item), used in
  place of the camera height (pairs with those future frames in the clip only, with their own
  baseline);
- (e) the rule's parts: no 5-step median, the 5-step median's lag (the true step smoothed the
  same way), the 100-pair normal median (each pair's own normal instead; the whole-run median
  is in (a)), a minimum road-inlier count;
  and the ratio per bin of true step length and of road-inlier parallax;
- (c) the ratio per bin of road-inlier count;
- (f) the keypoint cap: re-extracted with ``n_features`` doubled (4,000).
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("LP_NUM_THREADS", "1")
import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.bench_road_cue import before_cue
from benchmarks.common import SHARED_DATA, kitti_clip, parse_no_options, stream_pairs, write_results
from pairvo.core.geometry import invert_pose, rotvec_to_matrix
from pairvo.features.pair import FeatureConfig, pair_seed
from pairvo.features.preset import load_feature_preset
from pairvo.features.road_plane import (
    MOMENT_COLUMNS,
    NORMAL_COLUMNS,
    RoadPlaneConfig,
    RoadTracker,
    columns_to_moments,
    fit_road_plane,
    inv_d_for_normal,
    inverse_depths,
    moments_to_columns,
)
from pairvo.pipelines.readers import open_sequence

CLIPS = {"06": SHARED_DATA / "kitti" / "06-clip", "01": SHARED_DATA / "kitti" / "01-clip"}
SCALES = {"half": 0.5, "recorded": 1.0}
HEIGHT = 1.65  # KITTI's camera above the road, m
NEAR_FAR_M = 10.5  # the road inliers' median depth on both clips at half size
TURNING_DEG = 1.0  # the true rotation axis is a normal only where the car turns
MIN_SHORTFALL = 0.02  # no share where the baseline is this close to 1
cv2.setNumThreads(1)


@dataclasses.dataclass
class Pair:
    """One pair's PSC inliers (normalised, float64) and poses (``X1 = R·X0 + t``, ``t`` unit)."""

    index: int
    x0: np.ndarray
    x1: np.ndarray
    R_e: np.ndarray
    t_e: np.ndarray
    R_gt: np.ndarray
    t_gt: np.ndarray
    road: np.ndarray  # (N,) bool: the stored fit's road inliers
    flow_px: float  # median |u1 − u0| of the road inliers (NaN: no plane)


@dataclasses.dataclass
class Clip:
    cols: dict
    pairs: list[Pair | None]  # None: no E pose
    true: np.ndarray  # (P,) true step, m
    true_dir: np.ndarray  # (P, 3) true unit translation in camera-p axes
    rot_deg: np.ndarray  # (P,) true rotation angle
    axis: np.ndarray  # (P, 3) true rotation axis, pointing down (+y)
    poses: np.ndarray  # (P + 1, 4, 4) camera-to-world
    f: float
    seconds: float


def load_clip(path: Path, scale: float, conf: FeatureConfig) -> Clip:
    t0 = time.perf_counter()
    reader = kitti_clip(path, scale)
    K = reader.intrinsics.K
    results, cols = stream_pairs(reader, conf)
    gt = np.c_[[cols[c] for c in ("gt_tx", "gt_ty", "gt_tz", "gt_rx", "gt_ry", "gt_rz")]].T
    true = np.linalg.norm(gt[:, :3], axis=1)
    rot = np.linalg.norm(gt[:, 3:], axis=1)
    axis = gt[:, 3:] / np.maximum(rot, 1e-12)[:, None]
    axis *= np.where(axis[:, 1] < 0, -1.0, 1.0)[:, None]
    Ki = np.linalg.inv(K)
    pairs: list[Pair | None] = []
    for p, r in enumerate(results):
        if r.R is None or r.t is None:
            pairs.append(None)
            continue
        m, keep = r.matches, r.matches["psc_inlier"].astype(bool)
        u0 = np.c_[m["u0"], m["v0"]].astype(np.float64)[keep]  # keypoints are float32: exact
        u1 = np.c_[m["u1"], m["v1"]].astype(np.float64)[keep]
        x0 = (np.c_[u0, np.ones(len(u0))] @ Ki.T)[:, :2]
        x1 = (np.c_[u1, np.ones(len(u1))] @ Ki.T)[:, :2]
        road = m["road_inlier"].astype(bool)[keep]
        R_rel = rotvec_to_matrix(gt[p, 3:])  # T_p⁻¹ T_{p+1}: X_p = R_rel X_{p+1} + t_rel
        flow = float(np.median(np.linalg.norm(u1[road] - u0[road], axis=1))) if road.any() else float("nan")
        pairs.append(
            Pair(int(r.row["pair"]), x0, x1, r.R.T, -r.R.T @ r.t, R_rel.T, -R_rel.T @ gt[p, :3] / true[p], road, flow)
        )
    return Clip(
        cols,
        pairs,
        true,
        gt[:, :3] / true[:, None],
        np.degrees(rot),
        axis,
        np.asarray(reader.poses, np.float64),
        float(K[0, 0]),
        time.perf_counter() - t0,
    )


def refit(clip: Clip, conf: FeatureConfig, road: RoadPlaneConfig | None = None, true_pose=False, keep=None) -> dict:
    """The pairs' plane columns refitted on their PSC inliers (``keep(p, pair, s)`` → bool mask to
    pre-filter them, ``s`` the E inverse depths), with ``road`` settings and the E or true pose."""
    road = road or conf.road
    P = len(clip.pairs)
    out = {k: np.full(P, np.nan) for k in (*NORMAL_COLUMNS, *MOMENT_COLUMNS, "road_inv_d", "road_n_inliers")}
    for p, pair in enumerate(clip.pairs):
        if pair is None:
            continue
        R, t = (pair.R_gt, pair.t_gt) if true_pose else (pair.R_e, pair.t_e)
        sel = np.ones(len(pair.x0), bool)
        if keep is not None:
            sel = keep(p, pair, inverse_depths(pair.x0, pair.x1, pair.R_e, pair.t_e)[0])
        plane = fit_road_plane(pair.x0[sel], pair.x1[sel], R, t, clip.f, road, pair_seed(conf, pair.index))
        if plane is None:
            continue
        assert plane.A is not None and plane.b is not None
        for k, v in zip(NORMAL_COLUMNS, plane.normal):
            out[k][p] = v
        for k, v in moments_to_columns(plane.A, plane.b).items():
            out[k][p] = v
        out["road_inv_d"][p], out["road_n_inliers"][p] = plane.inv_d, plane.inliers.sum()
    return out


def smoothed(steps: np.ndarray, window: int = 5) -> np.ndarray:
    """The rule's causal median of the last ``window`` valid steps (``RoadTracker.smooth``)."""
    tracker = RoadTracker(step_window=window)
    return np.array([tracker.smooth(float(s), 0)[0] for s in steps])


def fixed_normal(cols: dict, normals: np.ndarray) -> np.ndarray:
    """(P,) each pair's distance refitted with the given (P, 3) normal, camera heights."""
    A, b = columns_to_moments(cols)
    with np.errstate(invalid="ignore"):
        step = inv_d_for_normal(A, b, normals)
    return np.where(step > 0, step, np.nan)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def perp(n: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``n`` (…, 3) with its component along the unit ``d`` (…, 3) removed, renormalised."""
    return unit(n - np.einsum("...i,...i->...", n, d)[..., None] * d)


def normals_of(cols: dict) -> np.ndarray:
    return np.stack([cols[k] for k in NORMAL_COLUMNS], 1)


def road_depths(clip: Clip, p: int) -> np.ndarray:
    """The stored fit's road inliers' depths (m): E triangulation × the true step."""
    pair = clip.pairs[p]
    if pair is None or not pair.road.any():
        return np.empty(0)
    s = inverse_depths(pair.x0[pair.road], pair.x1[pair.road], pair.R_e, pair.t_e)[0]
    return clip.true[p] / s[s > 0]


def road_ahead_distance(clip: Clip, p: int, mount: np.ndarray) -> float:
    """True distance (m) from camera p to the plane of the road under its later positions that lie
    across the pair's road-inlier depths (10–90 %); NaN where the clip ends before them.

    The road point under camera p+k is its centre + ``HEIGHT`` × the ``mount`` normal (camera axes)
    rotated into camera-p axes; the plane contains their chord and the mount's lateral axis."""
    depth = road_depths(clip, p)
    if len(depth) < 3:
        return float("nan")
    lo, hi = np.quantile(depth, [0.1, 0.9])
    T0 = invert_pose(clip.poses[p])
    g = np.array([(T0 @ T)[:3, 3] + HEIGHT * (T0 @ T)[:3, :3] @ mount for T in clip.poses[p + 1 :]])
    if not len(g) or g[-1, 2] < hi:
        return float("nan")
    g = g[(g[:, 2] >= lo) & (g[:, 2] <= hi)]
    if len(g) < 2:
        return float("nan")
    n = perp(mount, unit(g[-1] - g[0]))
    return float(np.median(g @ n))


def stats(ratio: np.ndarray, base: np.ndarray | None = None) -> dict:
    """Median ratio and median |ratio − 1| over the finite pairs, and the share of ``base``'s bias
    (its median over the same pairs) removed."""
    ok = np.isfinite(ratio)
    if not ok.any():
        return {"pairs": 0, "median_ratio": None, "median_abs_error": None}
    med = float(np.median(ratio[ok]))
    out = {"pairs": int(ok.sum()), "median_ratio": med, "median_abs_error": float(np.median(np.abs(ratio[ok] - 1)))}
    if base is not None:
        b = float(np.median(base[ok & np.isfinite(base)]))
        out["baseline_same_pairs"] = b
        out["share_removed"] = (med - b) / (1 - b) if abs(1 - b) >= MIN_SHORTFALL else None
    return out


def supported_pairs(cols: dict) -> np.ndarray:
    """(P,) bool: pairs with at least the median road-inlier count."""
    n_inl = cols["road_n_inliers"]
    return np.isfinite(n_inl) & (n_inl >= np.nanmedian(n_inl))


def mount_normal(clip: Clip) -> np.ndarray:
    """The camera's road normal (3,): the median over the supported pairs of the fitted normal made
    perpendicular to the true motion (a camera on a car moves parallel to the road under it)."""
    return unit(np.nanmedian(perp(normals_of(clip.cols), clip.true_dir)[supported_pairs(clip.cols)], 0))


def normal_ablations(clip: Clip) -> dict:
    """(a): the pair's steps refitted with a fixed normal → {name: (description, pair steps)}."""
    cols = clip.cols
    n_fit = normals_of(cols)
    supported = supported_pairs(cols)
    P = len(n_fit)
    n_perp = perp(n_fit, clip.true_dir)
    mount = mount_normal(clip)
    axis = np.where((clip.rot_deg > TURNING_DEG)[:, None], clip.axis, np.nan)
    level = np.broadcast_to(np.array([0.0, 1.0, 0.0]), (P, 3))
    e_dir = np.stack([cols[c] for c in ("e_tx", "e_ty", "e_tz")], 1)
    return {
        "normal_run_median": (
            "the run's median fitted normal (all pairs), non-causal: the tracked normal's end state",
            fixed_normal(cols, np.broadcast_to(unit(np.nanmedian(n_fit, 0)), (P, 3))),
        ),
        "normal_run_median_supported": (
            "the run's median fitted normal over the pairs with >= the median inlier count",
            fixed_normal(cols, np.broadcast_to(unit(np.nanmedian(n_fit[supported], 0)), (P, 3))),
        ),
        "normal_perp_true_motion": (
            "the pair's own normal with its component along the true motion removed (truth's pitch)",
            fixed_normal(cols, n_perp),
        ),
        "normal_mount_perp_true_motion": (
            "the run's median of those (the mount normal), made perpendicular to each pair's true motion",
            fixed_normal(cols, perp(np.broadcast_to(mount, (P, 3)), clip.true_dir)),
        ),
        "normal_perp_e_motion": (
            "no oracle: the pair's own normal with its component along the E direction removed",
            fixed_normal(cols, perp(n_fit, e_dir)),
        ),
        "normal_true_rotation_axis": (
            f"the true rotation axis, pairs turning > {TURNING_DEG} deg only",
            fixed_normal(cols, axis),
        ),
        "normal_level_reference": (
            "the camera's own down axis (0, 1, 0): no pitch or roll (reference)",
            fixed_normal(cols, level),
        ),
    }


def ablations(clip: Clip, conf: FeatureConfig) -> dict:
    """Every ablation → {name: {description, pair: ratio (P,) | None, rule: ratio (P,) | None}}."""
    cols, true = clip.cols, clip.true
    before_step, before_rule = before_cue(cols)  # the rule this breakdown is of
    out: dict = {}

    def add(name, description, pair=None, rule=None):
        out[name] = {"description": description, "pair": pair, "rule": rule}

    for name, (desc, step) in normal_ablations(clip).items():
        add(name, desc, HEIGHT * step / true, HEIGHT * smoothed(step) / true)
    refits = {
        "true_pose": ("fit with the true rotation and direction (same PSC inliers)", {"true_pose": True}),
        "tol_0.4px": ("inlier band 0.4 px (shipped 0.75)", {"road": dataclasses.replace(conf.road, tol_px=0.4)}),
        "tol_1.5px": ("inlier band 1.5 px", {"road": dataclasses.replace(conf.road, tol_px=1.5)}),
        "roi_narrow": ("ROI |x| < 0.25 (shipped 0.5)", {"road": dataclasses.replace(conf.road, max_abs_x=0.25)}),
        "near_only": (
            f"PSC inliers nearer than {NEAR_FAR_M} m only (E depth x true step)",
            {"keep": lambda p, pair, s: (s > 0) & (true[p] / np.where(s > 0, s, 1) < NEAR_FAR_M)},
        ),
        "far_only": (
            f"PSC inliers at {NEAR_FAR_M} m or farther only",
            {"keep": lambda p, pair, s: (s > 0) & (true[p] / np.where(s > 0, s, 1) >= NEAR_FAR_M)},
        ),
    }
    mount = mount_normal(clip)
    for name, (desc, kw) in refits.items():
        c2 = refit(clip, conf, **kw)
        add(name, desc, HEIGHT * c2["road_inv_d"] / true, HEIGHT * before_cue(c2)[1] / true)
        if name in ("near_only", "far_only"):  # the same points, the pitch fixed from the truth
            step = fixed_normal(c2, perp(np.broadcast_to(mount, (len(true), 3)), clip.true_dir))
            add(
                f"{name}_mount_normal",
                f"{desc}, refitted with the mount normal",
                HEIGHT * step / true,
                HEIGHT * smoothed(step) / true,
            )
    h_ahead = np.array([road_ahead_distance(clip, p, mount) for p in range(len(true))])
    add(
        "road_ahead_oracle",
        "the true distance to the road ahead (future poses) in place of the camera height",
        h_ahead * cols["road_inv_d"] / true,
        h_ahead * before_rule / true,
    )
    add(
        "rule_no_step_median",
        "the rule without the 5-step median (tracked normal, per pair)",
        None,
        HEIGHT * before_step / true,
    )
    valid_true = np.where(np.isfinite(before_step), true, np.nan)
    add(
        "rule_step_median_lag_removed",
        "the 5-step median over the true steps smoothed alike",
        None,
        HEIGHT * before_rule / smoothed(valid_true),
    )
    add(
        "rule_own_normal",
        "the rule on each pair's own fitted normal (no normal tracking)",
        None,
        HEIGHT * smoothed(cols["road_inv_d"]) / true,
    )
    for k in (15, 20):
        use = np.nan_to_num(cols["road_n_inliers"]) >= k
        add(
            f"min_inliers_{k}",
            f"pairs with >= {k} road inliers only (the rule carries the last step over the others)",
            np.where(use, HEIGHT * cols["road_inv_d"] / true, np.nan),
            HEIGHT * smoothed(np.where(use, before_step, np.nan)) / true,
        )
    out["_h_ahead"] = h_ahead
    return out


def binned(ratio: np.ndarray, key: np.ndarray, edges: list[float]) -> list[dict]:
    """``ratio`` (P,) in bins ``[edges[i], edges[i+1])`` of ``key`` (P,)."""
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (key >= lo) & (key < hi)
        rows.append({"from": float(lo), "to": float(hi), **stats(np.where(sel, ratio, np.nan))})
    return rows


def tertile_edges(v: np.ndarray) -> list[float]:
    q = np.nanquantile(v, [1 / 3, 2 / 3])
    return [float(np.nanmin(v)), float(q[0]), float(q[1]), float(np.nanmax(v)) + 1e-9]


def bins(clip: Clip) -> dict:
    """(c), (e): the own fit's ratio per bin of road inliers, true step length and parallax."""
    ratio = HEIGHT * clip.cols["road_inv_d"] / clip.true
    flow = np.array([np.nan if p is None else p.flow_px for p in clip.pairs])
    return {
        "road_inliers": binned(ratio, clip.cols["road_n_inliers"], [8, 12, 20, 30, 1e9]),
        "true_step_m": binned(ratio, clip.true, tertile_edges(clip.true)),
        "road_parallax_px": binned(ratio, flow, tertile_edges(flow)),
    }


def diagnostics(clip: Clip) -> dict:
    """The geometry behind the ablations: fitted normal vs the true motion, E vs true direction."""
    n = normals_of(clip.cols)
    e_t = np.stack([clip.cols[c] for c in ("e_tx", "e_ty", "e_tz")], 1)
    dot = np.einsum("ij,ij->i", n, clip.true_dir)
    mount = mount_normal(clip)
    return {
        "fitted_normal_median": np.nanmedian(n, 0).tolist(),
        "true_direction_median": np.median(clip.true_dir, 0).tolist(),
        "e_direction_median": np.nanmedian(e_t, 0).tolist(),
        "e_vs_true_direction_deg_median": float(
            np.degrees(np.nanmedian(np.arccos(np.clip(np.einsum("ij,ij->i", e_t, clip.true_dir), -1, 1))))
        ),
        # forward tilt of the fitted plane beyond the motion: the part of its pitch the truth does not share
        "normal_along_true_motion_median": float(np.nanmedian(dot)),
        "normal_along_true_motion_deg_median": float(np.degrees(np.arcsin(np.nanmedian(dot)))),
        "mount_normal": mount.tolist(),
        "mount_pitch_deg": float(np.degrees(np.arcsin(mount[2]))),
        "mount_roll_deg": float(np.degrees(np.arcsin(-mount[0]))),
        "road_inlier_depth_m_quartiles": np.quantile(
            np.concatenate([road_depths(clip, p) for p in range(len(clip.pairs))]), [0.25, 0.5, 0.75]
        ).tolist(),
        "true_step_m_range": [float(clip.true.min()), float(clip.true.max())],
        "true_rotation_deg_median": float(np.median(clip.rot_deg)),
    }


def measure(path: Path, scale: float, conf: FeatureConfig) -> dict:
    clip = load_clip(path, scale, conf)
    rule_step, rule = before_cue(clip.cols)
    base_pair = HEIGHT * clip.cols["road_inv_d"] / clip.true
    base_rule = HEIGHT * rule / clip.true
    rows = ablations(clip, conf)
    h_ahead = rows.pop("_h_ahead")
    out = {
        "pairs": len(clip.pairs),
        "stream_seconds": clip.seconds,
        "baseline": {
            "pair": stats(base_pair),
            "rule": stats(base_rule),
            "rule_tracked_normal_per_pair": stats(HEIGHT * rule_step / clip.true),
            "rule_distance_ratio": float(np.nansum(HEIGHT * rule) / np.sum(clip.true[np.isfinite(rule)])),
            "rule_ratio_first_last_10": [float(np.nanmedian(base_rule[:10])), float(np.nanmedian(base_rule[-10:]))],
        },
        "ablations": {
            name: {
                "description": row["description"],
                "pair": None if row["pair"] is None else stats(row["pair"], base_pair),
                "rule": None if row["rule"] is None else stats(row["rule"], base_rule),
            }
            for name, row in rows.items()
        },
        "road_ahead_distance_m_median": float(np.nanmedian(h_ahead)) if np.isfinite(h_ahead).any() else None,
        "bins": bins(clip),
        "diagnostics": diagnostics(clip),
    }
    wide = dataclasses.replace(conf, detect=dataclasses.replace(conf.detect, n_features=2 * conf.detect.n_features))
    clip2 = load_clip(path, scale, wide)
    out["ablations"]["n_features_x2"] = {
        "description": f"re-extracted with n_features {wide.detect.n_features} (shipped {conf.detect.n_features})",
        "pair": stats(HEIGHT * clip2.cols["road_inv_d"] / clip2.true, base_pair),
        "rule": stats(HEIGHT * before_cue(clip2.cols)[1] / clip2.true, base_rule),
        "road_inliers_median": float(np.nanmedian(clip2.cols["road_n_inliers"])),
        "keypoints_median": float(np.nanmedian(clip2.cols["n_kp0"])),
    }
    out["road_inliers_median"] = float(np.nanmedian(clip.cols["road_n_inliers"]))
    out["keypoints_median"] = float(np.nanmedian(clip.cols["n_kp0"]))
    return out


def main() -> dict:
    missing = [str(p) for p in CLIPS.values() if not p.is_dir()]
    if missing:
        raise FileNotFoundError(f"{missing}: the real KITTI clips are needed")
    conf, _ = load_feature_preset("sift")
    results: dict = {"preset": "sift", "camera_height_m": HEIGHT, "data": {}}
    t0 = time.perf_counter()
    for clip, path in CLIPS.items():
        for size, scale in SCALES.items():
            res = measure(path, scale, conf)
            intr = open_sequence(f"kitti:{path}").intrinsics
            w, h = intr.width, intr.height
            label = f"real KITTI {clip} clip, {round(w * scale)}x{round(h * scale)} ({size})"
            results["data"][label] = res
            print(label, json.dumps({k: v for k, v in res["baseline"].items()}), flush=True)
    results["wall_time_s"] = time.perf_counter() - t0
    write_results("road_bias", results)
    return results


if __name__ == "__main__":
    parse_no_options(__doc__)
    main()
