"""Road-plane scale cue benchmark: how true is the step length it gives, on real and rendered frames.

Writes benchmarks/results/road_plane.json. For every pair with an essential-matrix pose, the
cue's step (camera height × ``road_step``) over the true step length, for

- ``plane_tracked``: the pair's road inliers refitted with the running-median road normal
  (``pairvo.features.road_plane.road_cue``): what the model and the ``ground_plane`` rule use;
- ``plane_free``: the pair's own plane fit (normal and distance), before tracking;
- ``per_point_level``: the old rule (schema 1): every PSC inlier below the optical axis taken to
  lie on a level road at depth h / y, the median over the pair's points — the reference that
  real streets bias.

and the *road share*: of the PSC inliers below the horizon (y > 0.04), the fraction lying on the
road, i.e. within 5 % of the camera height of the plane at the true height (normal: the tracked
one; points triangulated with the true step). It says how much of what lies below the horizon
is road on a real street and in the renders: what the per-point rule gets wrong.

Data: the real KITTI 06 clip (real) at its own 1226×370 and at half size (613×185, the
renderer's scale class), and rendered open_road and park sequences (synthetic) with the
renderer's randomised camera mounts, rendered here.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("LP_NUM_THREADS", "1")
import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import kitti_clip, parse_no_options, stream_pairs, streamed_road_cue, write_results
from pairvo.features.pair import FeatureConfig
from pairvo.features.preset import load_feature_preset
from pairvo.features.road_plane import inverse_depths
from pairvo.pipelines.readers import open_sequence

CLIP = ROOT.parent / "shared" / "data" / "kitti" / "06-clip"
KITTI_HEIGHT = 1.65
RENDERED = {"open_road": 2, "park": 2}  # sequences per scenario
FRAMES = 60
ON_ROAD_TOL = 0.05  # × camera height
cv2.setNumThreads(1)


def _per_point_level(x0, x1, R, t, h: float) -> float:
    """The schema-1 rule: level road at depth h / y for every point below the axis; median step."""
    s, _ = inverse_depths(x0, x1, R, t)  # 1 / depth in steps
    below = x0[:, 1] > 0.04
    step = (h / x0[below, 1]) * s[below]  # depth (m) × inverse depth (1 / steps) = metres per step
    step = step[np.isfinite(step) & (step > 0) & (step < 5.0)]
    return float(np.median(step)) if len(step) else float("nan")


def measure(reader, conf: FeatureConfig, height: float) -> dict:
    results, cols = stream_pairs(reader, conf)
    cue = streamed_road_cue(results, cols)
    true = np.array([np.linalg.norm([r.row["gt_tx"], r.row["gt_ty"], r.row["gt_tz"]]) for r in results])
    ratios = {
        "plane_tracked": height * cue.step / true,
        "plane_free": height * cols["road_inv_d"] / true,
        "per_point_level": np.full(len(results), np.nan),
    }
    on_road, below = 0, 0
    for p, r in enumerate(results):
        if r.R is None or r.t is None:
            ratios["plane_tracked"][p] = ratios["plane_free"][p] = np.nan
            continue
        keep = r.matches["psc_inlier"].astype(bool)
        x0 = np.c_[r.matches["x0"], r.matches["y0"]][keep].astype(np.float64)
        x1 = np.c_[r.matches["x1"], r.matches["y1"]][keep].astype(np.float64)
        R = r.R.T
        t = -R @ r.t  # X1 = R X0 + t, unit t
        ratios["per_point_level"][p] = _per_point_level(x0, x1, R, t, height) / true[p]
        if not np.all(np.isfinite(cue.normal[p])):
            continue
        s, _ = inverse_depths(x0, x1, R, t)
        sel = (x0[:, 1] > 0.04) & (s > 0)
        X = np.c_[x0[sel], np.ones(sel.sum())] / s[sel, None] * true[p]  # metric, camera t
        below += int(sel.sum())
        on_road += int((np.abs(X @ cue.normal[p] - height) < ON_ROAD_TOL * height).sum())
    out = {"pairs": len(results), "road_share_below_horizon": on_road / max(below, 1)}
    for name, r in ratios.items():
        ok = np.isfinite(r)
        out[name] = {
            "pairs_with_cue": int(ok.sum()),
            "median_ratio": float(np.median(r[ok])) if ok.any() else None,
            "median_abs_error": float(np.median(np.abs(r[ok] - 1))) if ok.any() else None,
            "p90_abs_error": float(np.quantile(np.abs(r[ok] - 1), 0.9)) if ok.any() else None,
        }
    return out


def main() -> dict:
    conf, _ = load_feature_preset("sift")
    results: dict = {"preset": "sift", "data": {}}
    if CLIP.is_dir():
        for label, scale in (("real KITTI 06 clip, 1226x370", 1.0), ("real KITTI 06 clip, 613x185", 0.5)):
            reader = kitti_clip(CLIP, scale)
            results["data"][label] = {
                "kind": "real",
                "camera_height_m": KITTI_HEIGHT,
                **measure(reader, conf, KITTI_HEIGHT),
            }
            print(label, json.dumps(results["data"][label]["plane_tracked"]), flush=True)
    from pairvo.pipelines.synthesize import synthesize

    with tempfile.TemporaryDirectory() as tmp:
        for scenario, n in RENDERED.items():
            seq_root = synthesize(
                scenario, Path(tmp) / "synth", "test", sequences=n, frames=FRAMES, seed=7, progress=False
            )
            for d in sorted(p.parent for p in Path(seq_root).rglob("scene.json")):
                reader = open_sequence(f"synthetic:{d}")
                label = f"rendered {scenario} {d.name}, {reader.intrinsics.width}x{reader.intrinsics.height}"
                results["data"][label] = {
                    "kind": "synthetic",
                    "camera_height_m": reader.camera_height_m,
                    **measure(reader, conf, float(reader.camera_height_m)),
                }
                print(label, json.dumps(results["data"][label]["plane_tracked"]), flush=True)
    write_results("road_plane", results)
    return results


if __name__ == "__main__":
    parse_no_options(__doc__)
    main()
