"""What ``bench_illumination`` measures of one detector setting on one :class:`Dataset`: the table
cell (:func:`run`: matches, inliers, pose errors, PSC precision / recall against the match truth,
drift), the cost of the normalisation alone, the frame statistics AUTO looks at, and the
clahe / blur_clahe parameter sweep."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from benchmarks.bench_real_scale import rule_on
from benchmarks.common import stream_pairs
from benchmarks.illumination_sets import Dataset
from benchmarks.rendered_truth import match_truth
from pairvo.core.geometry import invert_pose
from pairvo.features.detect import Normalise, frame_stats, normalise_illumination
from pairvo.features.pair import PairStream
from pairvo.pipelines.report.illumination import median_of, pose_errors

SWEEP_CLIPS = (2.0, 3.0, 4.0)
SWEEP_SIGMAS = (0.5, 0.7, 1.0)
TRUE_PX = 1.0  # a true static correspondence: is_static and within this of the static flow
LOOSE_PX = 2.0  # the same at 2 px (a check that the 1 px reading is not set by localisation noise)


def with_detect(conf, **kw):
    return dataclasses.replace(conf, detect=dataclasses.replace(conf.detect, **kw))


def _q(values) -> dict:
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], np.float64)
    if not len(v):
        return {"median": None, "min": None, "max": None}
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def run(ds: Dataset, conf, rule=None, want_drift: bool = True) -> dict:
    """``conf`` on every sequence of ``ds``: the summary dict of one table cell."""
    rows, rot, tdir, methods = [], [], [], []
    tp = n_in = n_static = 0
    tp_true = n_true = tp_loose = n_loose = 0
    drift = None
    for s in ds.sequences:
        if s["reader"] is not None:  # real / derived: exactly what vo-infer streams
            results, cols = stream_pairs(s["reader"], conf)
        else:
            stream = PairStream(s["K"], conf)
            results = [
                r
                for i, img in enumerate(s["images"])
                if (r := stream.push(img, i, float(s["stamps"][i]), pose=s["poses"][i])) is not None
            ]
            cols = None
        for k, r in enumerate(results):
            row = r.row
            if k == 0:
                methods.append(row.get("norm0"))
            methods.append(row.get("norm1"))
            rows.append(row)
            f0, f1 = int(row["frame0"]), int(row["frame1"])
            T = invert_pose(s["poses"][f0]) @ s["poses"][f1]
            e_rot, e_tdir = pose_errors(r.R, r.t, T)
            if e_rot is not None:
                rot.append(e_rot)
            if e_tdir is not None:
                tdir.append(e_tdir)
            if s["ids"] is not None:
                m = r.matches
                u0, u1 = np.c_[m["u0"], m["v0"]].astype(np.float64), np.c_[m["u1"], m["v1"]].astype(np.float64)
                truth = match_truth(u0, u1, s["ids"][f0], s["ids"][f1], s["flows"][f0])
                keep, st = np.asarray(m["psc_inlier"], bool), truth["static"]
                true = st & (truth["off_static_px"] <= TRUE_PX)
                tp += int((keep & st).sum())
                n_in += int(keep.sum())
                n_static += int(st.sum())
                tp_true += int((keep & true).sum())
                n_true += int(true.sum())
                loose = st & (truth["off_static_px"] <= LOOSE_PX)
                tp_loose += int((keep & loose).sum())
                n_loose += int(loose.sum())
        if s["reader"] is not None and want_drift:
            d = rule_on(s["reader"], conf, rule, streamed=(results, cols))
            drift = {
                "true_step_drift_pct": d["true_step"]["drift_pct"],
                "ground_plane_drift_pct": d["ground_plane"]["drift_pct"] if "ground_plane" in d else None,
                "ground_plane_speed_rmse_mps": d["ground_plane"]["speed_rmse_mps"] if "ground_plane" in d else None,
                "cue_ratio_median": d["cue_ratio_median"],
            }
    counts = {m: methods.count(m) for m in sorted(set(methods), key=str)}
    out = {
        "pairs": len(rows),
        "matches_median": median_of([r["n_matches"] for r in rows]),
        "ransac_inliers_median": median_of([r["n_ransac_inliers"] for r in rows]),
        "psc_inliers_median": median_of([r["n_psc_inliers"] for r in rows]),
        "pairs_not_ok": sum(r["status"] != "ok" for r in rows),
        "rot_err_deg_median": median_of(rot),
        "tdir_err_deg_median": median_of(tdir),
        "tdir_err_deg_mean": float(np.mean(tdir)) if tdir else None,
        "pairs_with_pose": len(tdir),
        "frames": len(methods),
        "frames_by_method": counts,
        "share_frames_normalised": sum(v for m, v in counts.items() if m not in (None, "none")) / max(len(methods), 1),
    }
    if ds.sequences[0]["ids"] is not None:
        out.update(
            precision=tp / max(n_in, 1),
            recall=tp / max(n_static, 1),
            precision_true=tp_true / max(n_in, 1),
            recall_true=tp_true / max(n_true, 1),
            precision_true_2px=tp_loose / max(n_in, 1),
            recall_true_2px=tp_loose / max(n_loose, 1),
            psc_inliers=n_in,
            static_matches=n_static,
            true_static_matches=n_true,
        )
    if drift is not None:
        out.update(drift)
    return out


def cost(ds: Dataset, dconf, frames: int) -> dict:
    """ms per frame of ``normalise_illumination`` (statistics + choice + method), median over frames,
    and of ``frame_stats`` alone (what every method pays, NONE included)."""
    imgs = ds.frames[:frames]
    normalise_illumination(imgs[0], dconf)  # warm-up (CLAHE object, LUT, caches)
    t_norm, t_stats = [], []
    for img in imgs:
        t0 = time.perf_counter()
        normalise_illumination(img, dconf)
        t_norm.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        frame_stats(img)
        t_stats.append(time.perf_counter() - t0)
    return {"norm_ms_median": float(np.median(t_norm) * 1000), "stats_ms_median": float(np.median(t_stats) * 1000)}


def frame_statistics(ds: Dataset) -> dict:
    st = [frame_stats(img) for img in ds.frames]
    return {
        "frames": len(st),
        "brightness": _q([s.brightness for s in st]),
        "dark_fraction": _q([s.dark_fraction for s in st]),
        "dynamic_range": _q([s.dynamic_range for s in st]),
        "noise": _q([s.noise for s in st]),
        "stretched_noise": _q([s.stretched_noise for s in st]),
    }


def sweep(ds: Dataset, base, rule, known: dict) -> dict:
    """clahe over ``SWEEP_CLIPS``, blur_clahe over clips × ``SWEEP_SIGMAS``; the preset's own
    setting is taken from ``known`` (the method table) instead of being run twice."""
    d = base.detect
    out = {}
    for clip in SWEEP_CLIPS:
        out[f"clahe/clip{clip:g}"] = (
            known["clahe"]
            if clip == d.clahe_clip and "clahe" in known
            else run(ds, with_detect(base, normalise=Normalise.CLAHE, clahe_clip=clip), rule)
        )
        for sigma in SWEEP_SIGMAS:
            same = clip == d.clahe_clip and sigma == d.blur_sigma and "blur_clahe" in known
            out[f"blur_clahe/clip{clip:g}/sigma{sigma:g}"] = (
                known["blur_clahe"]
                if same
                else run(ds, with_detect(base, normalise=Normalise.BLUR_CLAHE, clahe_clip=clip, blur_sigma=sigma), rule)
            )
    return out
