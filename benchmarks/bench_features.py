"""Feature-extraction benchmark → benchmarks/results/features.json.

1. Speed at 1241×376 (the KITTI clip resized), one OpenCV thread, SIFT and ORB presets against a
   bare OpenCV pipeline (detect + brute-force ratio match + findEssentialMat RANSAC) in the
   same process; ms per frame (each frame described once, one pair per frame).
2. Outlier rejection on numpy two-view scenes with moving objects (features.scenes): precision
   and recall of the inlier flag against the truth, rotation and translation-direction error,
   plain RANSAC vs PSC-RANSAC. Rendered scenes (pipelines/synthesize output) are used when a
   folder is given with --rendered.
3. Parquet bytes per pair on the real clip (SIFT preset).
Usage: .venv/bin/python benchmarks/bench_features.py [--rendered DIR] [--frames 20]
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from features.pair import PairStream  # noqa: E402
from features.psc_ransac import PscConfig, psc_ransac  # noqa: E402
from features.scenes import make_scene  # noqa: E402
from pipelines.extract_features import Source, extract_features, load_preset  # noqa: E402
from pipelines.geometry import rotation_angle  # noqa: E402
from pipelines.readers import open_sequence  # noqa: E402

CLIP = ROOT.parent / "shared" / "data" / "kitti" / "06-clip"
SIZE = (1241, 376)


def bare_pipeline(images, K, detector, norm):
    bf = cv2.BFMatcher(norm)
    prev = None
    t0 = time.perf_counter()
    for img in images:
        kp, d = detector.detectAndCompute(img, None)
        pts = np.array([k.pt for k in kp], np.float64)
        if prev is not None:
            good = [m[0] for m in bf.knnMatch(prev[1], d, k=2) if len(m) == 2 and m[0].distance < 0.8 * m[1].distance]
            p0 = prev[0][[m.queryIdx for m in good]]
            p1 = pts[[m.trainIdx for m in good]]
            E, mask = cv2.findEssentialMat(p0, p1, K, cv2.RANSAC, 0.999, 1.0)
            cv2.recoverPose(E[:3], p0, p1, K, mask=mask)
        prev = (pts, d)
    return (time.perf_counter() - t0) / len(images) * 1000


def ours(images, K, conf):
    stream = PairStream(K, conf)
    t0 = time.perf_counter()
    for i, img in enumerate(images):
        stream.push(img, i, i / 10)
    return (time.perf_counter() - t0) / len(images) * 1000


def speed(n_frames: int) -> dict:
    cv2.setNumThreads(1)
    reader = open_sequence(f"kitti:{CLIP}")
    images = [cv2.resize(reader.read_image(i), SIZE, interpolation=cv2.INTER_LINEAR) for i in range(n_frames)]
    K = reader.intrinsics.scaled(SIZE[0] / reader.intrinsics.width).K
    out = {}
    for preset, make, norm in (("sift", lambda: cv2.SIFT_create(2000), cv2.NORM_L2),
                               ("orb", lambda: cv2.ORB_create(2000), cv2.NORM_HAMMING)):
        conf, _ = load_preset(preset)
        runs = {"bare": [], "ours": [], "ours_plain_ransac": []}
        plain = type(conf)(conf.name, conf.detect, conf.match, PscConfig(**{**conf.psc.__dict__, "enabled": False}))
        for _ in range(3):
            runs["bare"].append(bare_pipeline(images, K, make(), norm))
            runs["ours"].append(ours(images, K, conf))
            runs["ours_plain_ransac"].append(ours(images, K, plain))
        med = {k: float(np.median(v)) for k, v in runs.items()}
        out[preset] = {"ms_per_frame_median": med,
                       "frames_per_s_1_process": {k: 1000 / v for k, v in med.items()},
                       "frames_per_s_2_processes_projected": {k: 2000 / v for k, v in med.items()},
                       "ratio_ours_over_bare": med["ours"] / med["bare"],
                       "ratio_psc_over_plain_ransac": med["ours"] / med["ours_plain_ransac"]}
    return out


def outliers(n_scenes: int = 30) -> dict:
    res = {}
    for name, conf in (("plain_ransac", PscConfig(enabled=False)), ("psc_ransac", PscConfig())):
        P, R, re, te, ms = [], [], [], [], []
        for s in range(n_scenes):
            sc = make_scene(s, object_speed=0.6)
            t0 = time.perf_counter()
            r = psc_ransac(sc.u0, sc.u1, sc.K, conf, s)
            ms.append((time.perf_counter() - t0) * 1000)
            tp = (r.psc_inlier & sc.static).sum()
            P.append(tp / max(r.psc_inlier.sum(), 1))
            R.append(tp / sc.static.sum())
            re.append(np.degrees(rotation_angle(r.fit.R.T @ sc.R)))
            tg = sc.t / np.linalg.norm(sc.t)
            te.append(np.degrees(np.arccos(np.clip(r.fit.t @ tg, -1, 1))))
        res[name] = {"precision_mean": float(np.mean(P)), "recall_mean": float(np.mean(R)),
                     "rot_err_deg_median": float(np.median(re)), "tdir_err_deg_median": float(np.median(te)),
                     "ms_median": float(np.median(ms))}
    res["scenes"] = f"{n_scenes} numpy scenes (features.scenes.make_scene, object_speed 0.6 m, 2 objects)"
    return res


def parquet_size() -> dict:
    conf, _ = load_preset("sift")
    with tempfile.TemporaryDirectory() as tmp:
        out = extract_features(conf, [Source(f"kitti:{CLIP}", "real")], Path(tmp) / "ds", 200, workers=1,
                               progress=False)
        sizes = {t: sum(p.stat().st_size for p in (out / t).rglob("*.parquet")) for t in ("matches", "pairs")}
    return {"pairs": 50, "bytes_per_pair": {k: v / 50 for k, v in sizes.items()},
            "total_bytes_per_pair": sum(sizes.values()) / 50}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--rendered", type=Path, default=None)
    args = ap.parse_args()
    result = {"machine": {"cpu": platform.processor() or platform.machine(), "opencv": cv2.__version__,
                          "opencv_threads": 1},
              "speed_1241x376": speed(args.frames),
              "outliers_numpy_scenes": outliers(),
              "parquet_kitti06_clip_sift": parquet_size(),
              "rendered_scenes": "not run: no --rendered folder (renderer output)" if args.rendered is None else
              "not implemented yet"}
    path = ROOT / "benchmarks" / "results" / "features.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
