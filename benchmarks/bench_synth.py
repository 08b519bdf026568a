"""Renderer benchmark: frames/s on one core per scenario, and SIFT matches per pair vs real KITTI 06.

Writes benchmarks/results/synth.json. Two rates per scenario, llvmpipe limited to one thread:
render-only (draw, MSAA resolve, read-back, photometry; median per frame) and render+write (the
whole ``synthesize`` job, PNG writing included, steady state without the one-off set-up). The
previous results file is kept under "previous_run" for a before/after comparison. The baseline is the
real KITTI 06 clip (read with KittiReader), matched with the same SIFT + 0.7 ratio test.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ["LP_NUM_THREADS"] = "1"
import cv2  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from pipelines.readers import KittiReader  # noqa: E402
from pipelines.synth import load_object_ids, load_preset  # noqa: E402
from pipelines.synthesize import synthesize  # noqa: E402
from pipelines.synth.config import Split  # noqa: E402
from pipelines.synth.photometry import expose  # noqa: E402
from pipelines.synth.renderer import Renderer  # noqa: E402
from pipelines.synth.scene import Scene  # noqa: E402
from pipelines.synth.textures import make_textures  # noqa: E402
from pipelines.synth.trajectory import load_kitti_library, make_trajectory  # noqa: E402
from pipelines.synth.writer import scene_seed  # noqa: E402

FRAMES = 30
CLIP = ROOT.parent / "shared" / "data" / "kitti" / "06-clip"
cv2.setNumThreads(1)


def sift_matches(reader, seq_dir=None, scale=1.0):
    sift = cv2.SIFT_create()
    bf = cv2.BFMatcher(cv2.NORM_L2)
    feats = []
    for i in range(len(reader)):
        img = reader.read_image(i)
        if scale != 1.0:
            img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        feats.append(sift.detectAndCompute(img, None))
    counts, moving = [], []
    for i in range(len(feats) - 1):
        (k0, d0), (k1, d1) = feats[i], feats[i + 1]
        if d0 is None or d1 is None or len(k0) < 2 or len(k1) < 2:
            counts.append(0)
            continue
        good = [m for m, n in bf.knnMatch(d0, d1, k=2) if m.distance < 0.7 * n.distance]
        counts.append(len(good))
        if seq_dir is not None and good:
            ids = load_object_ids(seq_dir, i)
            pts = np.array([k0[m.queryIdx].pt for m in good])
            u = np.clip(np.round(pts[:, 0]).astype(int), 0, ids.shape[1] - 1)
            v = np.clip(np.round(pts[:, 1]).astype(int), 0, ids.shape[0] - 1)
            moving.append(float((ids[v, u] > 0).mean()))
    out = {"median_matches_per_pair": float(np.median(counts)), "mean_matches_per_pair": float(np.mean(counts)),
           "min_matches_per_pair": int(np.min(counts)), "pairs": len(counts)}
    if moving:
        out["median_moving_share"] = float(np.median(moving))
        out["mean_moving_share"] = float(np.mean(moving))
    return out


def render_only_ms(conf, frames: int) -> float:
    """Median ms per frame of render + read-back + photometry (no PNG), test sequence 0 of seed 0."""
    cam, ph = conf.camera, conf.photometry
    lib = load_kitti_library(conf.trajectory.kitti_dir) if Path(conf.trajectory.kitti_dir).is_dir() else None
    sseed = scene_seed(0, conf.scenario, Split.TEST, 0)
    traj = make_trajectory(frames, Split.TEST, conf.trajectory, cam.fps, np.random.default_rng([sseed, 5]), lib)
    lamps = ph.lamp_spacing if ph.lighting.value == "night" else 0.0
    scene = Scene(traj.poses, conf.scene, cam.height_m, sseed, cam.fps, lamps, ph.lamp_height)
    r = Renderer(cam, ph, make_textures(sseed), threads=1)
    r.set_ground(scene)
    times = []
    for i in range(frames):
        t0 = time.perf_counter()
        out = r.render(scene, traj.poses[i], i / cam.fps)
        expose(out.radiance, ph, np.random.default_rng(i))
        times.append(time.perf_counter() - t0)
    r.release()
    return 1e3 * float(np.median(times[1:]))  # the first frame builds the nearby pieces


def main() -> None:
    out = ROOT / "benchmarks" / "results" / "synth.json"
    previous = json.loads(out.read_text()) if out.is_file() else None
    results = {"frames_per_sequence": FRAMES, "resolution": "620x188", "threads": 1,
               "note": "synthetic numbers; KITTI 06 clip is the real baseline; frames/s are single-core "
                       "(LP_NUM_THREADS=1) medians on a shared 2-core machine, run under flock",
               "scenarios": {}}
    if CLIP.is_dir():
        real = KittiReader(CLIP)
        results["kitti06_full_res"] = sift_matches(real)
        results["kitti06_half_res"] = sift_matches(real, scale=0.5)  # same size as the renders
    with tempfile.TemporaryDirectory() as tmp:
        for scenario in ("open_road", "park", "night"):
            conf = load_preset(scenario)
            t0 = time.perf_counter()
            split_dir = synthesize(conf, tmp, "test", 1, FRAMES, seed=0, workers=1, progress=False)
            wall = time.perf_counter() - t0
            # per-frame rate without the one-off set-up (textures, context): a second, longer run
            t1 = time.perf_counter()
            synthesize(conf, Path(tmp) / "long", "test", 1, 2 * FRAMES, seed=0, workers=1, progress=False)
            wall2 = time.perf_counter() - t1
            per_frame = (wall2 - wall) / FRAMES
            seq = split_dir / "00"
            meta = json.loads((seq / "scene.json").read_text())
            ms = render_only_ms(conf, FRAMES)
            results["scenarios"][scenario] = {
                "frames_per_s_render_only": 1e3 / ms,
                "frames_per_s_including_setup": FRAMES / wall,
                "frames_per_s_render_and_write": 1.0 / per_frame if per_frame > 0 else None,
                "trajectory": meta["trajectory"]["source"],
                "sift": sift_matches(KittiReader(seq), seq),
            }
            print(scenario, json.dumps(results["scenarios"][scenario]), flush=True)
    if "kitti06_half_res" in results:
        base = results["kitti06_half_res"]["median_matches_per_pair"]
        for s in results["scenarios"].values():
            s["match_ratio_vs_kitti06_half_res"] = s["sift"]["median_matches_per_pair"] / base
    if previous is not None:
        previous.pop("previous_run", None)
        results["previous_run"] = previous
    out.parent.mkdir(parents=True, exist_ok=True)
    tmpf = out.with_suffix(".json.tmp")
    tmpf.write_text(json.dumps(results, indent=1))
    os.replace(tmpf, out)
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
