"""How much of a real clip's drift is the draw: the rules' drift over the feature stage's seeds.

Writes benchmarks/results/seed_spread.json. Every random choice of the feature stage (FLANN's
trees, the essential matrix's MAGSAC, the rotation model's and the two planes' RANSAC) draws from
the preset's ``seed`` (``pairvo.features.pair.pair_seed``). This streams the real KITTI 06 and 01
clips through the feature stage as ``vo-infer`` feeds the shipped SIFT models (half size: 613×185
and 620×188) once per seed, and scores on each run

- ``ground_plane`` (the plain road-plane rule: E rotation and direction, step = 1.65 m × the
  running median of the road step) and ``ground_plane_tracked`` (the step fused with the scale
  carried through tracked points), fitted on the other clip (their only parameter, the mean
  speed, is the fallback before the first road step);
- ``true_step``: the same E motion with the true step length, the floor of both;
- ``shipped_all``: the shipped ``all`` model (``models/pretrained/all``, torch) streaming the
  same frames through its own preset with the run's seed, as ``vo-infer`` does;
- ``cue_ratio_median``: the road step over the true step, median over pairs.

Drift: the final position error, the estimate anchored at the first true pose, no alignment, in %
of the distance travelled. The table gives each clip's mean ± standard deviation over the seeds:
a difference between two methods or two versions of the code smaller than that spread on one
seed is the draw, not the method. Everything here is real data.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.bench_real_scale import baseline_sequence, rule_on
from benchmarks.common import SHARED_DATA, stream_pairs, write_results

CLIPS = {"06": SHARED_DATA / "kitti" / "06-clip", "01": SHARED_DATA / "kitti" / "01-clip"}
METHODS = ("ground_plane", "ground_plane_tracked", "true_step", "shipped_all")
DEFAULT_SEEDS = 6


def _reader(clip: Path):
    from pairvo.pipelines.readers import ResizedReader, open_sequence

    return ResizedReader(open_sequence(f"kitti:{clip}"), 0.5)


def _model_drift(model, clip: Path, seed: int) -> float:
    """Drift (%) of ``model`` (a :class:`pairvo.models.session.VOModel`) on ``clip``, its preset's
    seed set to ``seed``, frames resized as ``vo-infer`` resizes them."""
    from pairvo.core.evaluation import evaluate_poses
    from pairvo.core.metrics import Alignment
    from pairvo.models.session import VOSession
    from pairvo.pipelines.readers import ResizedReader, open_sequence

    reader = open_sequence(f"kitti:{clip}")
    h, w = reader.read_image(0).shape[:2]
    frames = ResizedReader(reader, model.frame_scale(w, h))
    model.conf = dataclasses.replace(model.conf, seed=seed)
    session = VOSession(model, frames.intrinsics.K)
    for i in range(len(frames)):
        session.push(frames.read_image(i), float(frames.timestamps[i]))
    res = session.close()
    return float(evaluate_poses(reader.poses, res.poses, Alignment.NONE, reader.timestamps).drift_pct)


def _fitted_rules(streamed: tuple, name: str) -> dict:
    """The two road rules fitted on one streamed clip (its mean speed: their fallback)."""
    from pairvo.pipelines.baselines import build_baseline

    base, _ = baseline_sequence(streamed, name)
    return {rule: build_baseline(rule).fit([base], []) for rule in ("ground_plane", "ground_plane_tracked")}


def spread(seeds: int, preset: str = "sift") -> dict:
    """Per clip and seed: each method's drift and the cue ratio; per clip: mean and std over seeds."""
    from pairvo.features.preset import load_feature_preset
    from pairvo.models.session import VOModel

    base_conf, _ = load_feature_preset(preset)
    model = VOModel.load("all", "torch")
    runs: dict[str, list[dict]] = {clip: [] for clip in CLIPS}
    for seed in range(seeds):
        conf = dataclasses.replace(base_conf, seed=seed)
        streamed = {clip: stream_pairs(_reader(path), conf) for clip, path in CLIPS.items()}
        for clip in CLIPS:
            other = next(c for c in CLIPS if c != clip)
            rules = _fitted_rules(streamed[other], f"kitti/{other}-clip")
            res = rule_on(
                None,
                conf,
                rules["ground_plane"],
                streamed[clip],
                f"kitti/{clip}-clip",
                {"ground_plane_tracked": rules["ground_plane_tracked"]},
            )
            row = {m: res[m]["drift_pct"] for m in METHODS if m in res}
            row |= {"shipped_all": _model_drift(model, CLIPS[clip], seed), "cue_ratio_median": res["cue_ratio_median"]}
            runs[clip].append({"seed": seed, **row})
            print(f"seed {seed} kitti {clip}: " + ", ".join(f"{k} {v:.3f}" for k, v in row.items()), flush=True)
    summary = {
        clip: {
            key: {"mean": float(np.mean([r[key] for r in rows])), "std": float(np.std([r[key] for r in rows]))}
            for key in (*METHODS, "cue_ratio_median")
        }
        for clip, rows in runs.items()
    }
    return {"preset": preset, "seeds": seeds, "runs": runs, "summary": summary}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, help="feature-stage seeds 0 … N−1 (default 6)")
    args = p.parse_args(argv)
    missing = [str(path) for path in CLIPS.values() if not path.is_dir()]
    if missing:
        raise FileNotFoundError(f"{missing[0]}: the real KITTI clips are needed")
    res = spread(args.seeds)
    for clip, rows in res["summary"].items():
        print(f"kitti {clip}: " + ", ".join(f"{k} {v['mean']:.2f} ± {v['std']:.2f}" for k, v in rows.items()))
    write_results(
        "seed_spread",
        {
            "clips": {clip: str(path) for clip, path in CLIPS.items()},
            "resolution": "half (vo-infer's resize for the shipped SIFT models)",
            **res,
        },
    )
    return res


if __name__ == "__main__":
    main()
