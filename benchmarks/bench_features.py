"""Feature-extraction benchmark → benchmarks/results/features.json.

1. Speed at 1241×376 (the KITTI clip resized), one OpenCV thread, SIFT and ORB presets against a
   bare OpenCV pipeline (detect + brute-force ratio match + findEssentialMat RANSAC) in the
   same process; ms per frame (each frame described once, one pair per frame), and ms per pair
   by stage (detect+describe, FLANN match, plain RANSAC, PSC-RANSAC).
2. Throughput of ``extract_features`` (the batch job, Parquet included) at 1241×376 with 1 and 2
   worker processes (one single-threaded OpenCV each), frames/s, beside the bare pipeline.
3. Outlier rejection on numpy two-view scenes with moving objects (pairvo.features.scenes).
4. Outlier rejection on rendered traffic scenes of every scenario (pairvo.pipelines.synthesize, rendered
   into a temp folder each run): precision / recall of the inlier flag against ``is_static``
   (object-id truth) for plain RANSAC and PSC-RANSAC, rotation and translation-direction error
   of E from each inlier set against the ground-truth relative pose.
5. Parquet bytes per pair on the real clip (SIFT preset).
Run timing under the shared lock: flock /tmp/pairvo-bench.lock .venv/bin/python benchmarks/bench_features.py
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import dataclasses

from benchmarks.rendered_truth import match_truth, pair_flow
from pairvo.core.geometry import (
    invert_pose,
    rotation_angle,
)
from pairvo.core.scenarios import SCENARIOS
from pairvo.features.detect import make_detector
from pairvo.features.match import match_descriptors
from pairvo.features.pair import PairStream, describe_frame, pair_seed
from pairvo.features.preset import load_feature_preset
from pairvo.features.psc_ransac import PscConfig, psc_ransac
from pairvo.features.scenes import make_scene
from pairvo.pipelines.extraction.extract import extract_features
from pairvo.pipelines.extraction.sources import Source
from pairvo.pipelines.readers import open_sequence
from pairvo.pipelines.synth import load_object_ids
from pairvo.pipelines.synthesize import synthesize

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


def stages(images, K, conf) -> dict:
    """Median ms per pair of each stage of our pipeline (each frame described once)."""
    det = make_detector(conf.detect)
    t_det, t_match, t_plain, t_psc = [], [], [], []
    prev = None
    plain = dataclasses.replace(conf.psc, enabled=False)
    for i, img in enumerate(images):
        t0 = time.perf_counter()
        cur = describe_frame(img, conf, i, i / 10, detector=det)
        t_det.append(time.perf_counter() - t0)
        if prev is not None:
            seed = pair_seed(conf, prev.index)
            cv2.setRNGSeed(seed)
            t0 = time.perf_counter()
            m = match_descriptors(prev.kp.desc, cur.kp.desc, conf.detect.detector.binary, conf.match)
            t_match.append(time.perf_counter() - t0)
            u0, u1 = prev.kp.pt[m.idx0].astype(np.float64), cur.kp.pt[m.idx1].astype(np.float64)
            t0 = time.perf_counter()
            psc_ransac(u0, u1, K, plain, seed)
            t_plain.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            psc_ransac(u0, u1, K, conf.psc, seed)
            t_psc.append(time.perf_counter() - t0)
        prev = cur
    med = lambda v: float(np.median(v) * 1000)  # noqa: E731
    return {
        "detect_describe": med(t_det),
        "flann_match": med(t_match),
        "plain_ransac": med(t_plain),
        "psc_ransac": med(t_psc),
        "psc_extra_over_plain": med(t_psc) - med(t_plain),
    }


def speed(n_frames: int) -> dict:
    cv2.setNumThreads(1)
    reader = open_sequence(f"kitti:{CLIP}")
    images = [cv2.resize(reader.read_image(i), SIZE, interpolation=cv2.INTER_LINEAR) for i in range(n_frames)]
    K = reader.intrinsics.scaled(SIZE[0] / reader.intrinsics.width).K
    out = {}
    for preset, make, norm in (
        ("sift", lambda: cv2.SIFT_create(2000), cv2.NORM_L2),
        ("orb", lambda: cv2.ORB_create(2000), cv2.NORM_HAMMING),
    ):
        conf, _ = load_feature_preset(preset)
        runs = {"bare": [], "ours": [], "ours_plain_ransac": []}
        plain = type(conf)(conf.name, conf.detect, conf.match, PscConfig(**{**conf.psc.__dict__, "enabled": False}))
        for _ in range(3):
            runs["bare"].append(bare_pipeline(images, K, make(), norm))
            runs["ours"].append(ours(images, K, conf))
            runs["ours_plain_ransac"].append(ours(images, K, plain))
        med = {k: float(np.median(v)) for k, v in runs.items()}
        out[preset] = {
            "ms_per_frame_median": med,
            "frames_per_s_1_process": {k: 1000 / v for k, v in med.items()},
            "ms_per_pair_by_stage": stages(images, K, conf),
            "ratio_ours_over_bare": med["ours"] / med["bare"],
            "ratio_psc_over_plain_ransac": med["ours"] / med["ours_plain_ransac"],
            # the goal's reading: what PSC adds to plain RANSAC, as a share of the bare pipeline
            "psc_extra_over_bare": (med["ours"] - med["ours_plain_ransac"]) / med["bare"],
        }
    return out


def _resized_clip(folder: Path) -> Path:
    """The KITTI clip at 1241×376 as a KITTI sequence folder (calibration scaled)."""
    reader = open_sequence(f"kitti:{CLIP}")
    s = SIZE[0] / reader.intrinsics.width
    k = reader.intrinsics.scaled(s)
    (folder / "image_0").mkdir(parents=True)
    (folder / "calib.txt").write_text(f"P0: {k.fx} 0 {k.cx} 0 0 {k.fy} {k.cy} 0 0 0 1 0\n")
    (folder / "times.txt").write_text("".join(f"{t:.6f}\n" for t in reader.timestamps))
    for i in range(len(reader)):
        cv2.imwrite(
            str(folder / "image_0" / f"{i:06d}.png"),
            cv2.resize(reader.read_image(i), SIZE, interpolation=cv2.INTER_LINEAR),
        )
    return folder


def throughput(copies: int = 4) -> dict:
    """frames/s of the batch job (spawned workers, Parquet writing included) at 1241×376, over
    ``copies`` sequences (the clip under several names), so that process start-up is amortised
    as in a real batch."""
    cv2.setNumThreads(1)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        clip = _resized_clip(Path(tmp) / "clip")
        for k in range(1, copies):  # hard links: same bytes, another sequence name
            shutil.copytree(clip, Path(tmp) / f"clip{k}", copy_function=os.link)
        names = ["clip"] + [f"clip{k}" for k in range(1, copies)]
        reader = open_sequence(f"kitti:{clip}")
        n = len(reader) * copies
        images = [reader.read_image(i) for i in range(len(reader))]
        for preset, make, norm in (
            ("sift", lambda: cv2.SIFT_create(2000), cv2.NORM_L2),
            ("orb", lambda: cv2.ORB_create(2000), cv2.NORM_HAMMING),
        ):
            conf, chunk = load_feature_preset(preset)
            res = {"bare_1_process": 1000 / bare_pipeline(images, reader.intrinsics.K, make(), norm)}
            for workers in (1, 2):
                runs = []
                for rep in range(2):
                    t0 = time.perf_counter()
                    extract_features(
                        conf,
                        [Source(f"kitti:{Path(tmp) / name}", "bench") for name in names],
                        Path(tmp) / f"{preset}{workers}{rep}",
                        chunk,
                        workers=workers,
                        progress=False,
                    )
                    runs.append(n / (time.perf_counter() - t0))
                res[f"extract_features_{workers}_workers"] = float(np.median(runs))
            out[preset] = res
    out["note"] = (
        f"{n} frames ({copies} sequences of {len(reader)}), the preset's chunk_frames (one task per "
        "sequence); frames/s "
        "of the whole job incl. process spawn, PNG decoding and Parquet writing; bare pipeline in this "
        "process, one OpenCV thread, on the decoded frames"
    )
    return out


def _rendered_pairs(seq_dir: Path, conf) -> list[dict]:
    """Matches of every pair of a rendered sequence with their truth (as extract-features makes them)."""
    reader = open_sequence(f"synthetic:{seq_dir}")
    det = make_detector(conf.detect)
    frames = [describe_frame(reader.read_image(i), conf, i, 0.0, detector=det) for i in range(len(reader))]
    ids = [load_object_ids(seq_dir, i) for i in range(len(reader))]
    out = []
    for i in range(len(frames) - 1):
        seed = pair_seed(conf, i)
        cv2.setRNGSeed(seed)
        m = match_descriptors(frames[i].kp.desc, frames[i + 1].kp.desc, conf.detect.detector.binary, conf.match)
        u0, u1 = frames[i].kp.pt[m.idx0].astype(np.float64), frames[i + 1].kp.pt[m.idx1].astype(np.float64)
        out.append(
            {
                "u0": u0,
                "u1": u1,
                **match_truth(u0, u1, ids[i], ids[i + 1], pair_flow(seq_dir, reader, i)),
                "K": reader.intrinsics.K,
                "T": invert_pose(reader.poses[i]) @ reader.poses[i + 1],
                "seed": seed,
            }
        )
    return out


def _score(pairs: list[dict], psc: PscConfig) -> dict:
    """Pooled precision / recall of the inlier flag against is_static, pose errors, and the
    precision an oracle would reach by also dropping every kept moving match whose flow is more
    than 1 px from the static-world flow at its true depth (the rest no motion test can see)."""
    tp = n_in = n_static = moving = separable = 0
    rot, tdir = [], []
    for p in pairs:
        r = psc_ransac(p["u0"], p["u1"], p["K"], psc, p["seed"])
        keep, s = r.psc_inlier, p["static"]
        tp += int((keep & s).sum())
        n_in += int(keep.sum())
        n_static += int(s.sum())
        moving += int((keep & ~s).sum())
        separable += int((keep & ~s & (p["off_static_px"] > 1.0)).sum())
        if r.fit is None:
            continue
        R_rel = r.fit.R.T
        t_rel = -R_rel @ r.fit.t
        rot.append(np.degrees(rotation_angle(R_rel.T @ p["T"][:3, :3])))
        g = p["T"][:3, 3]
        if np.linalg.norm(g) > 1e-6:
            tdir.append(np.degrees(np.arccos(np.clip(t_rel @ g / np.linalg.norm(g) / np.linalg.norm(t_rel), -1, 1))))
    return {
        "precision": tp / max(n_in, 1),
        "recall": tp / max(n_static, 1),
        "inliers": n_in,
        "moving_matches_kept": moving,
        "moving_kept_within_1px_of_static_flow": moving - separable,
        "precision_bound_1px_oracle": tp / max(n_in - separable, 1),
        "rot_err_deg_median": float(np.median(rot)),
        "tdir_err_deg_median": float(np.median(tdir)),
        "tdir_err_deg_mean": float(np.mean(tdir)),
        "pairs_with_pose": len(rot),
    }


def rendered(n_seq: int = 3, n_frames: int = 30, preset: str = "sift") -> dict:
    """Plain RANSAC vs PSC-RANSAC on freshly rendered sequences of every scenario (pooled
    precision / recall over all matches of a scenario)."""
    conf, _ = load_feature_preset(preset)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for scenario in SCENARIOS:
            split_dir = synthesize(
                scenario, tmp, split="test", sequences=n_seq, frames=n_frames, seed=0, workers=1, progress=False
            )
            pairs = [p for d in sorted(split_dir.iterdir()) if d.is_dir() for p in _rendered_pairs(d, conf)]
            out[scenario] = {
                "pairs": len(pairs),
                "matches": int(sum(len(p["u0"]) for p in pairs)),
                "moving_matches": int(sum((~p["static"]).sum() for p in pairs)),
                "plain_ransac": _score(pairs, dataclasses.replace(conf.psc, enabled=False)),
                "psc_ransac": _score(pairs, conf.psc),
            }
    out["setup"] = (
        f"{n_seq} x {n_frames} frames per scenario (split test, seed 0, renderer presets), "
        f"preset {preset}; truth is_static from the object-id maps of both frames"
    )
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
        res[name] = {
            "precision_mean": float(np.mean(P)),
            "recall_mean": float(np.mean(R)),
            "rot_err_deg_median": float(np.median(re)),
            "tdir_err_deg_median": float(np.median(te)),
            "ms_median": float(np.median(ms)),
        }
    res["scenes"] = f"{n_scenes} numpy scenes (pairvo.features.scenes.make_scene, object_speed 0.6 m, 2 objects)"
    return res


def parquet_size() -> dict:
    conf, _ = load_feature_preset("sift")
    with tempfile.TemporaryDirectory() as tmp:
        out = extract_features(
            conf, [Source(f"kitti:{CLIP}", "real")], Path(tmp) / "ds", 200, workers=1, progress=False
        )
        sizes = {t: sum(p.stat().st_size for p in (out / t).rglob("*.parquet")) for t in ("matches", "pairs")}
    return {
        "pairs": 50,
        "bytes_per_pair": {k: v / 50 for k, v in sizes.items()},
        "total_bytes_per_pair": sum(sizes.values()) / 50,
    }


SECTIONS = ("speed", "throughput", "numpy", "rendered", "parquet")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--rendered-frames", type=int, default=30)
    ap.add_argument("--rendered-sequences", type=int, default=3)
    ap.add_argument(
        "--sections",
        default=",".join(SECTIONS),
        help=f"comma-separated subset of {SECTIONS}; the others keep their stored results",
    )
    args = ap.parse_args()
    wanted = [x for x in args.sections.split(",") if x]
    bad = set(wanted) - set(SECTIONS)
    if bad:
        raise SystemExit(f"unknown section(s) {sorted(bad)}, expected some of {SECTIONS}")
    run = {
        "speed": ("speed_1241x376", lambda: speed(args.frames)),
        "throughput": ("throughput_1241x376", throughput),
        "numpy": ("outliers_numpy_scenes", outliers),
        "rendered": ("outliers_rendered_scenes", lambda: rendered(args.rendered_sequences, args.rendered_frames)),
        "parquet": ("parquet_kitti06_clip_sift", parquet_size),
    }
    path = ROOT / "benchmarks" / "results" / "features.json"
    result = json.loads(path.read_text()) if path.is_file() else {}
    result.pop("rendered_scenes", None)
    result["machine"] = {
        "cpu": platform.processor() or platform.machine(),
        "opencv": cv2.__version__,
        "opencv_threads": 1,
    }
    for name in wanted:  # each section is saved as soon as it is done
        key, fn = run[name]
        result[key] = fn()
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(json.dumps(result, indent=2) + "\n")
        tmp.replace(path)
        print(json.dumps({key: result[key]}, indent=2), flush=True)


if __name__ == "__main__":
    main()
