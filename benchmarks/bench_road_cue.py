"""The road cue before and after issue 22's fix, on the real dev clips and on renders made to
reproduce what failed; and what the new cue costs per pair.

Writes benchmarks/results/road_cue.json. Real data (KITTI 06 and 01 clips, as recorded and
halved) and synthetic (the open_road test preset, 4 sequences × 80 frames, park and night 2 × 80,
seed 7, and the motion/street cases of ``configs/synth/motion_tests.yaml``, 100 frames each:
stop-and-go, creep, junction turn, crest, narrow parked street; rendered here into a temporary
folder).

Each sequence is streamed once through the feature stage (``sift``). Ratio = camera height × the
cue's step / the true step (the renders' own mount height, 1.65 m on KITTI), per pair with image
motion and a pose; cells: median ratio / median |ratio − 1|. The cues:

- **before**: the rule of 2026-12-17, rebuilt here from the pairs table: each pair's road inliers
  refitted with the causal 100-pair median of the fitted normals (``inv_d_for_normal`` on the
  stored moments), then the 5-step median (what the ``ground_plane`` rule and the model read);
- **sparse** / **photometric**: the two per-pair steps of ``road_cue`` apart — the plane fitted to
  the PSC inliers, and the photometric sweep of the road patch (``pairvo.features.road_photometric``;
  ``photometric_share``: the pairs where it measured one);
- **pair** / **rule**: the road step used (the photometric one where measured, else the sparse
  one): the road under the camera (``pairvo.features.road_plane.road_cue``: normal
  perpendicular to the pair's motion, vertical curvature tracked over 5 pairs), per pair and its
  5-step median (the ``ground_plane`` rule now);
- **fused**: that step fused with the scale carried through tracked points
  (``pairvo.features.carried_scale``: the ``ground_plane_tracked`` rule and the model's prior).

Cost: ``road_cue`` called once per pair with a carried tracker, as streaming inference calls it,
on the real 06 clip at 613×185, one thread: the median ms per pair of the new cue and of the
before-cue's read-time part (its tracked refit), in the same process.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("LP_NUM_THREADS", "1")
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import SHARED_DATA, kitti_clip, match_columns, parse_no_options, stream_pairs, write_results
from pairvo.pipelines.report.road_cue import step_ratio_stats

CLIPS = {"06": SHARED_DATA / "kitti" / "06-clip", "01": SHARED_DATA / "kitti" / "01-clip"}
RENDER_SEED, RENDER_SEQUENCES, RENDER_FRAMES, CASE_FRAMES = 7, 4, 80, 100
CASES = ("stop_and_go", "creep", "junction_turn", "crest", "narrow_parked_street")


def before_cue(cols: dict) -> tuple[np.ndarray, np.ndarray]:
    """The rule of 2026-12-17 from a pairs table → (each pair's step refitted with the causal
    100-pair median normal, its 5-step median) (P,) each, camera heights."""
    from pairvo.features.road_plane import NORMAL_COLUMNS, RoadTracker, columns_to_moments, inv_d_for_normal

    normals = np.stack([np.asarray(cols[k], np.float64) for k in NORMAL_COLUMNS], 1)
    A, b = columns_to_moments(cols)
    tracker, recent = RoadTracker(), []
    steps, out = np.full(len(normals), np.nan), np.full(len(normals), np.nan)
    for p, n in enumerate(normals):
        if np.all(np.isfinite(n)):
            recent = (recent + [n])[-100:]
        step = np.nan
        if recent and np.all(np.isfinite(b[p])):
            med = np.median(np.stack(recent), 0)
            step = float(inv_d_for_normal(A[p], b[p], med / np.linalg.norm(med)))
        steps[p] = step if step > 0 else np.nan
        out[p] = tracker.smooth(steps[p], 0)[0]
    return steps, out


def measure(reader, height: float) -> dict:
    from pairvo.features.preset import load_feature_preset
    from pairvo.features.road_plane import road_cue

    results, cols = stream_pairs(reader, load_feature_preset("sift")[0])
    true = np.linalg.norm(np.c_[cols["gt_tx"], cols["gt_ty"], cols["gt_tz"]], axis=1)
    moving = (cols["status"] == "ok") & (true > 0.05)
    m, idx = match_columns(results)
    cue = road_cue(cols, m, idx)
    return {
        "height_m": height,
        "before": step_ratio_stats(before_cue(cols)[1], true, height, moving),
        "sparse": step_ratio_stats(cue.sparse_step, true, height, moving),
        "photometric": step_ratio_stats(cue.photo_step, true, height, moving),
        "photometric_share": float(np.mean(cue.photometric[moving])) if moving.any() else None,
        "pair": step_ratio_stats(cue.step, true, height, moving),
        "rule": step_ratio_stats(cue.smoothed, true, height, moving),
        "fused": step_ratio_stats(cue.carried.fused, true, height, moving),
        "curvature_median": float(np.median(cue.curvature)),
        "carried_links_median": float(np.median(cue.carried.links)),
    }


def cost(reader) -> dict:
    """Median ms per pair of the streaming road cue (one call per pair), new and before."""
    from pairvo.features.preset import load_feature_preset
    from pairvo.features.road_plane import RoadTracker, road_cue

    results, cols = stream_pairs(reader, load_feature_preset("sift")[0])
    tracker, new, old = RoadTracker(), [], []
    for p, r in enumerate(results):
        one = {k: v[p : p + 1] for k, v in cols.items()}
        m, idx = match_columns([r])
        t0 = time.perf_counter()
        road_cue(one, m, idx, tracker)
        new.append(time.perf_counter() - t0)
    for _ in range(3):  # the before-cue's whole-sequence loop, per pair
        t0 = time.perf_counter()
        before_cue(cols)
        old.append((time.perf_counter() - t0) / len(results))
    return {"new_ms_per_pair": 1e3 * float(np.median(new)), "before_ms_per_pair": 1e3 * float(np.median(old))}


def renders(tmp: Path) -> dict[str, tuple[Path, float]]:
    """Render the open_road, park and night test sequences and the motion cases → {name: (folder,
    mount height)}."""
    from benchmarks.render_motion_cases import render_cases
    from pairvo.pipelines.synth.presets import load_synth_preset as load_synth
    from pairvo.pipelines.synth.sequences import synthesize

    out = {}
    for scenario, count in (("open_road", RENDER_SEQUENCES), ("park", 2), ("night", 2)):
        root = synthesize(
            load_synth(scenario),
            tmp / scenario,
            "test",
            count,
            RENDER_FRAMES,
            seed=RENDER_SEED,
            workers=1,
            progress=False,
        )
        for k in range(count):
            out[f"{scenario} test {k:02d}"] = root / f"{k:02d}"
    for name, folder in render_cases(tmp / "cases", CASE_FRAMES, list(CASES)).items():
        out[name] = folder
    return {k: (v, json.loads((v / "scene.json").read_text())["camera_mount"]["height_m"]) for k, v in out.items()}


def main() -> dict:
    from pairvo.pipelines.readers import ResizedReader, open_sequence

    missing = [str(p) for p in CLIPS.values() if not p.is_dir()]
    if missing:
        raise FileNotFoundError(f"{missing}: the real KITTI clips are needed")
    t0 = time.perf_counter()
    results: dict = {"real": {}, "synthetic": {}}
    for clip, path in CLIPS.items():
        for size, scale in (("recorded", 1.0), ("half", 0.5)):
            reader = kitti_clip(path, scale)
            results["real"][f"{clip}/{size}"] = measure(reader, 1.65)
            print(clip, size, json.dumps(results["real"][f"{clip}/{size}"]), flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, (folder, height) in renders(Path(tmp)).items():
            results["synthetic"][name] = measure(open_sequence(f"synthetic:{folder}"), height)
            print(name, json.dumps(results["synthetic"][name]), flush=True)
    results["cost_06_half"] = cost(ResizedReader(open_sequence(f"kitti:{CLIPS['06']}"), 0.5))
    results["wall_time_s"] = time.perf_counter() - t0
    write_results("road_cue", results)
    return results


if __name__ == "__main__":
    parse_no_options(__doc__)
    main()
