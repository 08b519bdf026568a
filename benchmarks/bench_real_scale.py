"""Metric scale on real footage: the demo's `all` model and the road-plane rule on the real KITTI 06 clip.

Writes benchmarks/results/real_scale.json. Needs `make demo` first (its features and `all` run).

- **LSTM**: the `all` model as `make demo` trains it (configs/scenarios/all.yaml with the report's
  `lstm:` overrides), with seeds 0, 1 and 2 (`train-lstm --seed`; seed 0 is the demo's own run,
  the others are trained here on the same data and reused by fingerprint). Each is run with
  `vo-infer`'s library call on the real clip fed at its own 1226×370 and at 613×185 (six runs);
  `vo-infer` brings both to the model's training width by default (`pipelines.infer.resize_factor`:
  the full-size frames by an exact ½ to 613 px, the half-size ones not at all), so both runs see
  the same 613×185 frames: their agreement is by construction; the rule rows show what the
  native full resolution does to the cue.
- **ground_plane**: E rotation and direction, step = 1.65 m × the running-median road-plane step
  (the `ground_plane` baseline of the report), on the clip's features at native 1226×370 and at
  613×185 (no further resize).
- **true step**: the same E motion with the ground-truth step length: the floor of both.

Drift is the final position error with the estimate anchored at the first true pose, no
alignment, in % of the distance travelled; ATE here is unaligned too (anchored); speed RMSE in m/s.
Everything here is real data.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import machine  # noqa: E402

CLIP = ROOT.parent / "shared" / "data" / "kitti" / "06-clip"
DEMO = ROOT / "outputs" / "demo"
HEIGHT = 1.65
SEEDS = (0, 1, 2)
RESOLUTIONS = {"1226x370": 1.0, "613x185": 0.5}


def _score(gt: np.ndarray, est: np.ndarray, stamps: np.ndarray) -> dict:
    from pipelines.metrics import Alignment, evaluate_poses

    m = evaluate_poses(gt, est, Alignment.NONE, stamps)
    return {"drift_pct": m.drift_pct, "ate_m": m.ate.rmse, "speed_rmse_mps": m.speed_rmse_mps}


def _reader(scale: float):
    from pipelines.readers import ResizedReader, open_sequence

    reader = open_sequence(f"kitti:{CLIP}")
    return reader if scale == 1.0 else ResizedReader(reader, scale)


def train_seeds() -> dict[int, Path]:
    """The demo's `all` run for each seed (trained when missing, reused by fingerprint)."""
    from pipelines.scenario_report import load_report_config
    from pipelines.train_lstm import load_scenario_config, train_lstm

    report = load_report_config(ROOT / "configs" / "report.yaml")
    runs = {}
    for seed in SEEDS:
        sc = load_scenario_config("all")
        sc.update(features=str(DEMO / "features"), runs=str(DEMO / "runs"))
        sc["train"].update(report.get("lstm") or {})
        sc["train"]["seed"] = seed
        runs[seed] = train_lstm(sc, progress=False)
    return runs


def rule_on(reader, conf) -> dict:
    """The ground_plane rule (and the true-step floor) on ``reader``'s frames, streamed through the
    feature stage: E motion, step = camera height × the running-median road-plane step."""
    from features.pair import PairStream
    from features.road_plane import road_cue
    from pipelines.baselines.geometric import road_plane_steps
    from pipelines.geometry import compose_relative

    stream = PairStream(reader.intrinsics.K, conf)
    rows = []
    for i in range(len(reader)):
        r = stream.push(reader.read_image(i), i, float(reader.timestamps[i]), pose=reader.poses[i])
        if r is None:
            continue
        rows.append(r.row)
    cols = {k: np.array([np.nan if r[k] is None else r[k] for r in rows], dtype=np.float64)
            for k in rows[0] if k not in ("split", "status")}
    cue = road_cue(cols)
    gt_t = np.stack([cols["gt_tx"], cols["gt_ty"], cols["gt_tz"]], 1)
    gt_r = np.stack([cols["gt_rx"], cols["gt_ry"], cols["gt_rz"]], 1)
    e_t = np.stack([cols["e_tx"], cols["e_ty"], cols["e_tz"]], 1)
    e_r = np.stack([cols["e_rx"], cols["e_ry"], cols["e_rz"]], 1)
    ok = np.isfinite(e_t).all(1) & np.isfinite(e_r).all(1)
    # flagged pairs carry the previous pair's motion (as the baselines do)
    for p in range(len(ok)):
        if not ok[p]:
            e_t[p], e_r[p] = (e_t[p - 1], e_r[p - 1]) if p else ((0, 0, 1), (0, 0, 0))
    true_len = np.linalg.norm(gt_t, axis=1)
    dt = cols["t1"] - cols["t0"]
    valid = np.isfinite(cue.step)
    rule_len = road_plane_steps(cue.step, valid, np.full(len(dt), HEIGHT), true_len.mean() / dt.mean() * dt, 5)
    gt = compose_relative(np.concatenate([gt_t, gt_r], 1))
    stamps = np.concatenate([cols["t0"][:1], cols["t1"]])
    res = {}
    for name, length in (("ground_plane", rule_len), ("true_step", true_len)):
        est = compose_relative(np.concatenate([e_t * length[:, None], e_r], 1))
        res[name] = _score(gt, est, stamps)
    res["cue_ratio_median"] = float(np.nanmedian(HEIGHT * cue.step / true_len))
    return res


def main() -> dict:
    if not CLIP.is_dir():
        raise FileNotFoundError(f"{CLIP}: the real KITTI clip is needed")
    if not (DEMO / "features" / "_manifest.json").is_file():
        raise FileNotFoundError(f"{DEMO}: run `make demo` first")
    from pipelines.extract_features import load_preset
    from pipelines.infer import infer

    results: dict = {"machine": machine(), "data": "real KITTI 06 clip, frames 0-50 (50 pairs)",
                     "camera_height_m": HEIGHT, "lstm": {}, "rule": {}}
    runs = train_seeds()
    gt_reader = _reader(1.0)
    gt = gt_reader.poses
    with tempfile.TemporaryDirectory() as tmp:
        for seed, run in runs.items():
            for label, scale in RESOLUTIONS.items():
                res = infer(run, _reader(scale), Path(tmp) / f"s{seed}-{label}.txt", "kitti", camera_height=HEIGHT,
                            progress=False)
                est = gt[0] @ res.poses        # vo-infer starts at the identity: anchor at the first true pose
                results["lstm"][f"seed{seed}/{label}"] = {"run": run.name, "scale": res.scale,
                                                          **_score(gt, est, gt_reader.timestamps)}
                print(f"lstm seed {seed} {label}:", json.dumps(results["lstm"][f"seed{seed}/{label}"]), flush=True)
        for label, scale in RESOLUTIONS.items():
            results["rule"][label] = rule_on(_reader(scale), load_preset("sift")[0])
            print(f"rule {label}:", json.dumps(results["rule"][label]), flush=True)
    drifts = [v["drift_pct"] for v in results["lstm"].values()]
    speeds = [v["speed_rmse_mps"] for v in results["lstm"].values()]
    results["summary"] = {"lstm_drift_pct_max": max(drifts), "lstm_drift_pct_median": float(np.median(drifts)),
                          "lstm_speed_rmse_max": max(speeds),
                          "rule_drift_pct": {k: v["ground_plane"]["drift_pct"] for k, v in results["rule"].items()}}
    out = ROOT / "benchmarks" / "results" / "real_scale.json"
    tmp_path = out.with_suffix(".json.tmp")
    tmp_path.write_text(json.dumps(results, indent=2, default=float) + "\n")
    os.replace(tmp_path, out)
    return results


if __name__ == "__main__":
    main()
