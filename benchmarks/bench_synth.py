"""Renderer benchmark: frames/s on one core per scenario, and SIFT matches per pair vs real KITTI 06.

Writes benchmarks/results/synth.json. Rates per scenario, llvmpipe limited to one thread
(LP_NUM_THREADS=1) and OpenCV to one:

- render-only: draw, read-back and photometry (``writer.develop``) of one frame, no file
  writing; median over the frames after the first (which builds the nearby pieces).
- render+write: the job that writes a sequence (``writer.render_sequence``, the per-sequence
  step of ``synthesize``) with one llvmpipe thread; median interval between consecutive
  frames written, so the one-off set-up (textures, context, shaders) is left out.
- including set-up: frames / wall time of that whole call.

(``synthesize`` itself gives each worker cpu_count / workers llvmpipe threads, so timing it
measured two cores for render+write while render-only ran on one.) The previous results
file is kept under "previous_run" for a before/after comparison. The baseline is the real
KITTI 06 clip (read with KittiReader), matched with the same SIFT + 0.7 ratio test.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ["LP_NUM_THREADS"] = "1"
import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import machine, parse_no_options
from pairvo.core.scenarios import SCENARIOS
from pairvo.pipelines.readers import KittiReader
from pairvo.pipelines.synth import load_object_ids, load_synth_preset
from pairvo.pipelines.synth.config import Split
from pairvo.pipelines.synth.renderer import Renderer
from pairvo.pipelines.synth.scene import Scene
from pairvo.pipelines.synth.textures import make_textures
from pairvo.pipelines.synth.trajectory import load_kitti_library, make_trajectory
from pairvo.pipelines.synth.writer import SequenceTask, develop, render_sequence, scene_seed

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
    out = {
        "median_matches_per_pair": float(np.median(counts)),
        "mean_matches_per_pair": float(np.mean(counts)),
        "min_matches_per_pair": int(np.min(counts)),
        "pairs": len(counts),
    }
    if moving:
        out["median_moving_share"] = float(np.median(moving))
        out["mean_moving_share"] = float(np.mean(moving))
    return out


def _library(conf):
    return load_kitti_library(conf.trajectory.kitti_dir) if Path(conf.trajectory.kitti_dir).is_dir() else None


def render_only(conf, frames: int) -> tuple[float, str]:
    """Median ms per frame of render + read-back + photometry (no file writing), test sequence 0 of
    seed 0 (the sequence render_and_write writes), and the GL renderer's name."""
    cam, ph = conf.camera, conf.photometry
    sseed = scene_seed(0, conf.scenario, Split.TEST, 0)
    traj = make_trajectory(
        frames, Split.TEST, conf.trajectory, cam.fps, np.random.default_rng([sseed, 5]), _library(conf)
    )
    lamps = ph.lamp_spacing if ph.lighting.value == "night" else 0.0
    scene = Scene(traj.poses, conf.scene, cam.height_m, sseed, cam.fps, lamps, ph.lamp_height)
    r = Renderer(cam, ph, make_textures(sseed), threads=1)
    r.set_ground(scene)
    K = cam.intrinsics()
    times = []
    for i in range(frames):
        t0 = time.perf_counter()
        out = r.render(scene, traj.poses[i], i / cam.fps)
        develop(out, ph, K, traj.poses, i, sseed)
        times.append(time.perf_counter() - t0)
    name = r.ctx.info.get("GL_RENDERER", "?")
    r.release()
    return 1e3 * float(np.median(times[1:])), name  # the first frame builds the nearby pieces


def render_and_write(conf, out_dir: Path, frames: int) -> tuple[Path, float, float]:
    """Write test sequence 0 of seed 0 with one llvmpipe thread: (folder, median ms between
    consecutive frames written, wall s of the whole call including set-up)."""
    stamps: list[float] = []
    task = SequenceTask(conf, Split.TEST, 0, 0, frames, str(out_dir / conf.scenario / "test"), threads=1)
    t0 = time.perf_counter()
    seq = render_sequence(task, _library(conf), progress=lambda n: stamps.append(time.perf_counter()))
    wall = time.perf_counter() - t0
    return seq, 1e3 * float(np.median(np.diff(stamps))), wall


def main() -> None:
    out = ROOT / "benchmarks" / "results" / "synth.json"
    previous = json.loads(out.read_text()) if out.is_file() else None
    results = {
        "frames_per_sequence": FRAMES,
        "resolution": "620x188",
        "threads": 1,
        "machine": machine(),
        "note": "synthetic numbers; KITTI 06 clip is the real baseline; frames/s are single-core "
        "(LP_NUM_THREADS=1, one OpenCV thread) medians on a shared 2-core machine, run under flock",
        "scenarios": {},
    }
    if CLIP.is_dir():
        real = KittiReader(CLIP)
        results["kitti06_full_res"] = sift_matches(real)
        results["kitti06_half_res"] = sift_matches(real, scale=0.5)  # same size as the renders
    with tempfile.TemporaryDirectory() as tmp:
        for scenario in SCENARIOS:
            conf = load_synth_preset(scenario)
            seq, ms_write, wall = render_and_write(conf, Path(tmp), FRAMES)
            ms_render, gl = render_only(conf, FRAMES)
            meta = json.loads((seq / "scene.json").read_text())
            results["renderer"] = gl
            results["scenarios"][scenario] = {
                "frames_per_s_render_only": 1e3 / ms_render,
                "frames_per_s_render_and_write": 1e3 / ms_write,
                "frames_per_s_including_setup": FRAMES / wall,
                "ms_per_frame_render_only": ms_render,
                "ms_per_frame_render_and_write": ms_write,
                "trajectory": meta["trajectory"]["source"],
                "speed_m_per_frame": float(
                    np.median(np.linalg.norm(np.diff(KittiReader(seq).poses[:, :3, 3], axis=0), axis=1))
                ),
                "sift": sift_matches(KittiReader(seq), seq),
            }
            print(scenario, json.dumps(results["scenarios"][scenario]), flush=True)
    if "kitti06_half_res" in results:
        base = results["kitti06_half_res"]["median_matches_per_pair"]
        for s in results["scenarios"].values():
            s["match_ratio_vs_kitti06_half_res"] = s["sift"]["median_matches_per_pair"] / base
        clip_poses = KittiReader(CLIP).poses
        step = float(np.median(np.linalg.norm(np.diff(clip_poses[:, :3, 3], axis=0), axis=1)))
        results["kitti06_speed_m_per_frame"] = step
        # like with like: the match count falls with the distance driven between frames, and the
        # open_road benchmark sequence drives about twice the clip's; the same preset at the clip's speed
        conf = load_synth_preset("open_road")
        speed = step * conf.camera.fps
        at_speed = dataclasses.replace(
            conf, trajectory=dataclasses.replace(conf.trajectory, speed_min=speed, speed_max=speed)
        )
        with tempfile.TemporaryDirectory() as tmp:
            seq, _, _ = render_and_write(at_speed, Path(tmp), FRAMES)
            sift = sift_matches(KittiReader(seq), seq)
        results["open_road_at_kitti06_speed"] = {
            "speed_m_per_s": speed,
            "sift": sift,
            "match_ratio_vs_kitti06_half_res": sift["median_matches_per_pair"] / base,
        }
    if previous is not None:
        previous.pop("previous_run", None)
        results["previous_run"] = previous
    out.parent.mkdir(parents=True, exist_ok=True)
    tmpf = out.with_suffix(".json.tmp")
    tmpf.write_text(json.dumps(results, indent=1))
    os.replace(tmpf, out)
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    parse_no_options(__doc__)
    main()
