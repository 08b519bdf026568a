"""Metric scale on real footage: the demo's `all` model and the road-plane rule on the real KITTI 06 clip.

Writes benchmarks/results/real_scale.json. Needs `make demo` first (its features and `all` run).

- **LSTM**: the `all` model as `make demo` trains it (configs/scenarios/all.yaml with the report's
  `lstm:` overrides), with seeds 0, 1 and 2 (`train-lstm --seed`; seed 0 is the demo's own run,
  the others are trained here on the same data and reused by fingerprint). Each is run with
  `vo-infer`'s library call on the real clip fed at its own 1226×370 and at 613×185 (six runs);
  `vo-infer` brings both to the model's training width by default (`pairvo.models.session.resize_factor`:
  the full-size frames by an exact ½ to 613 px, the half-size ones not at all), so both runs see
  the same 613×185 frames: their agreement is by construction; the rule rows show what the
  native full resolution does to the cue.
- **ground_plane**: the report's `ground_plane` baseline (E rotation and direction, step = 1.65 m ×
  the running-median road-plane step; fitted on the demo's training split, whose mean speed is
  only the fallback before the first road plane), on the clip streamed through the feature stage
  at native 1226×370 and at 613×185 (no further resize).
- **true step**: the same E motion with the ground-truth step length: the floor of both.

Drift is the final position error with the estimate anchored at the first true pose, no
alignment, in % of the distance travelled; ATE here is unaligned too (anchored); speed RMSE in m/s.
Everything here is real data.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import kitti_clip, parse_no_options, stream_pairs, streamed_road_cue, write_results
from pairvo.core.scenarios import ALL, SCENARIOS

CLIP = ROOT.parent / "shared" / "data" / "kitti" / "06-clip"
DEMO = ROOT / "outputs" / "demo"
HEIGHT = 1.65
SEEDS = (0, 1, 2)
RESOLUTIONS = {"1226x370": 1.0, "613x185": 0.5}


def _score(gt: np.ndarray, est: np.ndarray, stamps: np.ndarray) -> dict:
    from pairvo.core.evaluation import evaluate_poses
    from pairvo.core.metrics import Alignment

    m = evaluate_poses(gt, est, Alignment.NONE, stamps)
    return {"drift_pct": m.drift_pct, "ate_m": m.ate.rmse, "speed_rmse_mps": m.speed_rmse_mps}


def _reader(scale: float):
    return kitti_clip(CLIP, scale)


def train_seeds() -> dict[int, Path]:
    """The demo's `all` run for each seed (trained when missing, reused by fingerprint)."""
    from pairvo.pipelines.report.config import load_report_config
    from pairvo.pipelines.training.lstm import train_lstm
    from pairvo.pipelines.training.scenario import load_scenario_config

    report = load_report_config("report", base=ROOT)
    runs = {}
    for seed in SEEDS:
        sc = load_scenario_config(ALL).override(
            features=DEMO / "features", runs=DEMO / "runs", train={**report.lstm, "seed": seed}
        )
        runs[seed] = train_lstm(sc, progress=False)
    return runs


def rule_baseline():
    """The report's ``ground_plane`` baseline, fitted on the demo's training split (its only
    parameter, the mean speed, is the fallback before the first road plane)."""
    from pairvo.pipelines.baselines import build_baseline, load_baseline_sequences

    train = load_baseline_sequences(DEMO / "features", list(SCENARIOS), "train")
    return build_baseline("ground_plane").fit(train, [])


def baseline_sequence(streamed: tuple, name: str = "kitti/06-clip"):
    """What :func:`benchmarks.common.stream_pairs` returned for a clip → its
    :class:`pairvo.pipelines.baselines.BaselineSequence` (the model's inputs, as ``vo-infer`` builds
    them) and its true relative motions (P, 6) ``[t, rotvec]``."""
    from pairvo.features.road_plane import RoadTracker
    from pairvo.models.sentences import pair_tensors
    from pairvo.models.windows import SequenceTensors
    from pairvo.pipelines.baselines import BaselineSequence

    results, cols = streamed
    tracker = RoadTracker()
    tensors = [pair_tensors(r, 1, tracker) for r in results]
    target = np.stack([cols[c] for c in ("gt_tx", "gt_ty", "gt_tz", "gt_rx", "gt_ry", "gt_rz")], 1)
    seq = SequenceTensors(
        name,
        np.stack([t[0] for t in tensors]),
        np.stack([t[1] for t in tensors]),
        np.stack([t[2] for t in tensors]),
        target.astype(np.float32),
        "kitti",
        "test",
        np.concatenate([cols["t0"][:1], cols["t1"]]),
        heights=np.full(len(results), HEIGHT),
    )
    return BaselineSequence(seq, f"kitti:{name}"), target


def rule_on(
    reader, conf, rule, streamed: tuple | None = None, name: str = "kitti/06-clip", rules: dict | None = None
) -> dict:
    """``rule`` (the ground_plane baseline; None: the true-step floor only) and the true-step
    floor on ``reader``'s frames, streamed through the feature stage as ``vo-infer`` streams them
    (or ``streamed``, what :func:`benchmarks.common.stream_pairs` returned for them). ``rules``:
    more fitted baselines by name, scored alike."""
    from pairvo.core.geometry import compose_relative
    from pairvo.pipelines.baselines import build_baseline

    results, cols = stream_pairs(reader, conf) if streamed is None else streamed
    base, target = baseline_sequence((results, cols), name)
    gt = compose_relative(target)
    oracle = build_baseline("geometric_oracle").fit([base], [])
    res = {
        name: _score(gt, compose_relative(model.predict(base)), base.tensors.timestamps)
        for name, model in (("ground_plane", rule), *(rules or {}).items(), ("true_step", oracle))
        if model is not None
    }
    true = np.linalg.norm(target[:, :3], axis=1)
    res["cue_ratio_median"] = float(np.nanmedian(HEIGHT * streamed_road_cue(results, cols).step / true))
    return res


def main() -> dict:
    if not CLIP.is_dir():
        raise FileNotFoundError(f"{CLIP}: the real KITTI clip is needed")
    if not (DEMO / "features" / "_manifest.json").is_file():
        raise FileNotFoundError(f"{DEMO}: run `make demo` first")
    from pairvo.features.preset import load_feature_preset
    from pairvo.pipelines.infer import infer

    results: dict = {
        "data": "real KITTI 06 clip, frames 0-50 (50 pairs)",
        "camera_height_m": HEIGHT,
        "lstm": {},
        "rule": {},
    }
    runs = train_seeds()
    rule = rule_baseline()
    gt_reader = _reader(1.0)
    gt = gt_reader.poses
    with tempfile.TemporaryDirectory() as tmp:
        for seed, run in runs.items():
            for label, scale in RESOLUTIONS.items():
                res = infer(
                    run,
                    _reader(scale),
                    Path(tmp) / f"s{seed}-{label}.txt",
                    "kitti",
                    camera_height_m=HEIGHT,
                    progress=False,
                )
                est = gt[0] @ res.poses  # vo-infer starts at the identity: anchor at the first true pose
                results["lstm"][f"seed{seed}/{label}"] = {
                    "run": run.name,
                    "scale": res.scale,
                    **_score(gt, est, gt_reader.timestamps),
                }
                print(f"lstm seed {seed} {label}:", json.dumps(results["lstm"][f"seed{seed}/{label}"]), flush=True)
        for label, scale in RESOLUTIONS.items():
            results["rule"][label] = rule_on(_reader(scale), load_feature_preset("sift")[0], rule)
            print(f"rule {label}:", json.dumps(results["rule"][label]), flush=True)
    drifts = [v["drift_pct"] for v in results["lstm"].values()]
    speeds = [v["speed_rmse_mps"] for v in results["lstm"].values()]
    results["summary"] = {
        "lstm_drift_pct_max": max(drifts),
        "lstm_drift_pct_median": float(np.median(drifts)),
        "lstm_speed_rmse_max": max(speeds),
        "rule_drift_pct": {k: v["ground_plane"]["drift_pct"] for k, v in results["rule"].items()},
    }
    write_results("real_scale", results)
    return results


if __name__ == "__main__":
    parse_no_options(__doc__)
    main()
