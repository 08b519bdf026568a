"""The LSTM per scenario, beside its ablations, on the rendered test split of each scenario.

For each scenario: train on its train split (val for stopping), evaluate statefully on its test
split — KITTI t_err / r_err (paths >= 100 m), metric ATE (SE(3) alignment only: the model must
find scale itself), speed RMSE — for

* ``full``: the MotionNet as shipped (token-set encoder + pair columns + geometry head);
* ``no_geometry``: without the essential-matrix columns and the geometry head (what the
  geometry buys);
* ``no_road_prior``: without the road-plane scale prior (a free positive step: what the road
  plane buys);
* ``flow_grid``: another "features as text" encoding — no token encoder; each pair's matches
  become a fixed 4 × 8 grid histogram of mean flow (dx, dy) and log count, appended to the
  pair columns.

Also the wall time of training and of a stateful pass over a 1,000-pair sequence on one core.
Data: the feature dataset of ``make demo`` (``outputs/demo/features``) unless ``PAIRVO_BENCH_FEATURES``
points elsewhere. All numbers are synthetic (rendered scenes).

``corpus``: the shipped corpus's results (``make models``' corpus report,
``outputs/corpus/report/results.json``, or ``PAIRVO_BENCH_CORPUS_REPORT``): every method trained on
the same corpus, the mean and standard deviation over its seeds of the headline figures on each
in-scenario test set (and the ``all`` models on every set), the road-plane rule as a row, and the
generalization figure; the training itself is ``make models``' (not repeated here).
"""

from __future__ import annotations

import copy
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import median_seconds, parse_no_options, write_results
from pairvo.core.evaluation import evaluate_poses
from pairvo.core.geometry import compose_relative
from pairvo.core.metrics import Alignment
from pairvo.core.scenarios import SCENARIOS
from pairvo.models.data import load_split
from pairvo.models.feature_spec import GEOMETRY_COLUMNS
from pairvo.models.motion_rules import trajectory_steps
from pairvo.models.net import MotionNet, MotionNetConfig
from pairvo.models.train import fit, predict_sequence
from pairvo.models.windows import SequenceTensors
from pairvo.pipelines.training.scenario import load_scenario_config

REPO = Path(__file__).resolve().parents[1]
FEATURES = Path(os.environ.get("PAIRVO_BENCH_FEATURES", REPO / "outputs/demo/features"))
GRID = (4, 8)
CORPUS_REPORT = Path(os.environ.get("PAIRVO_BENCH_CORPUS_REPORT", REPO / "outputs/corpus/report/results.json"))
#: the figures of the corpus section
CORPUS_METRICS = ("t_err_pct", "r_err_deg_per_100m", "ate_se3_m", "drift_pct", "speed_rmse_mps")


def corpus_spread(path: Path = CORPUS_REPORT) -> dict | None:
    """The corpus report's spread over seeds: {method: {"train→test": {metric: {mean, std, n}}}} for
    the in-scenario cells and the ``all`` models', plus each method's generalization figure; None
    when ``make models`` has not written the report."""
    if not path.is_file():
        return None
    import json

    results = json.loads(path.read_text())
    spread = results.get("seed_spread") or {}
    out: dict = {"report": str(path), "seeds": spread.get("seeds"), "methods": {}}
    for cell in spread.get("cells", []):
        if cell["train"] != cell["test"] and cell["train"] != "all":
            continue
        metrics = cell.get("metrics") or {}
        row = {k: {f: (metrics.get(k) or {}).get(f) for f in ("mean", "std", "n")} for k in CORPUS_METRICS}
        row["deterministic"] = cell.get("deterministic")
        out["methods"].setdefault(cell["method"], {})[f"{cell['train']}→{cell['test']}"] = row
    out["generalization_ate"] = spread.get("generalization_ate")
    return out


def flow_grid(seq: SequenceTensors) -> SequenceTensors:
    """Replace the token set by a grid histogram of flow appended to the pair columns."""
    gy, gx = GRID
    x0, y0, dx, dy = (seq.tokens[..., i] for i in range(4))
    # normalised coordinates of a KITTI-like camera span about x ∈ [-0.9, 0.9], y ∈ [-0.3, 0.3]
    cx = np.clip(((x0 + 0.9) / 1.8 * gx).astype(int), 0, gx - 1)
    cy = np.clip(((y0 + 0.3) / 0.6 * gy).astype(int), 0, gy - 1)
    cell = cy * gx + cx
    feats = np.zeros((len(seq), gy * gx, 3), np.float32)
    for p in range(len(seq)):
        m = seq.mask[p]
        c = cell[p][m]
        n = np.bincount(c, minlength=gy * gx).astype(np.float32)
        sx = np.bincount(c, weights=dx[p][m], minlength=gy * gx)
        sy = np.bincount(c, weights=dy[p][m], minlength=gy * gx)
        feats[p, :, 0] = sx / np.maximum(n, 1)
        feats[p, :, 1] = sy / np.maximum(n, 1)
        feats[p, :, 2] = np.log1p(n)
    out = copy.copy(seq)
    out.pairs = np.concatenate([seq.pairs, feats.reshape(len(seq), -1)], 1)
    out.tokens = seq.tokens[:, :1] * 0
    out.mask = seq.mask[:, :1] & False
    return out


def drop_geometry(seq: SequenceTensors) -> SequenceTensors:
    out = copy.copy(seq)
    out.pairs = seq.pairs[:, GEOMETRY_COLUMNS:]
    return out


VARIANTS = {
    "full": (lambda s: s, {}),
    "no_geometry": (drop_geometry, {"geometry_prior": False}),
    "no_road_prior": (lambda s: s, {"ground_step_idx": -1, "ground_count_idx": -1}),  # free step only
    "flow_grid": (flow_grid, {"use_tokens": False}),
}


def _metrics(gt: np.ndarray, est: np.ndarray, timestamps) -> dict:
    m = evaluate_poses(gt, est, Alignment.SE3, timestamps)
    return {
        "t_err_pct": None if m.kitti is None else m.kitti.t_err_pct,
        "r_err_deg_per_100m": None if m.kitti is None else m.kitti.r_err_deg_per_100m,
        "ate_se3_m": m.ate.rmse,
        "drift_pct": m.drift_pct,
        "speed_rmse_mps": m.speed_rmse_mps,
        "path_length_m": m.path_length_m,
    }


def _mean(rows: list[dict]) -> dict:
    keys = rows[0].keys() if rows else []
    return {
        k: (float(np.mean([r[k] for r in rows if r[k] is not None])) if any(r[k] is not None for r in rows) else None)
        for k in keys
    }


def score(net, seqs, originals=None) -> dict:
    """The network's own motions on ``seqs`` (a variant's inputs) composed, mean figures over the
    sequences; and under ``with_rules`` the same motions through
    :func:`pairvo.models.motion_rules.trajectory_steps` (what ``vo-infer``, ``evaluate`` and the
    report compose), which reads the ``originals``' pair columns (the variant may have dropped some)."""
    originals = seqs if originals is None else originals
    rows, ruled = [], []
    for s, o in zip(seqs, originals, strict=True):
        motion = predict_sequence(net, s)
        gt = compose_relative(s.target.astype(np.float64))
        rows.append(_metrics(gt, compose_relative(motion), s.timestamps))
        steps = trajectory_steps(motion, o.pairs, heights=o.height_scale()[:, 0])
        ruled.append(_metrics(gt, compose_relative(steps), s.timestamps))
    return {**_mean(rows), "with_rules": _mean(ruled)}


def main() -> dict:
    if not (FEATURES / "_manifest.json").is_file():
        raise FileNotFoundError(f"{FEATURES} has no feature dataset: run `make demo` first")
    torch.set_num_threads(1)
    results = {"data": f"synthetic (rendered), {FEATURES}", "scenarios": {}}
    for scenario in SCENARIOS:
        conf = load_scenario_config(scenario)
        budget, height = conf.tokens_per_pair, conf.camera_height_m
        train = load_split(FEATURES, [scenario], "train", budget, height)
        val = load_split(FEATURES, [scenario], "val", budget, height)
        test = load_split(FEATURES, [scenario], "test", budget, height)
        res = {"train_pairs": int(sum(len(s) for s in train)), "test_pairs": int(sum(len(s) for s in test))}
        for name, (transform, net_over) in VARIANTS.items():
            tconf = conf.override(net=net_over).train_config()
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                out = fit([transform(s) for s in train], [transform(s) for s in val], tconf, Path(tmp), progress=False)
                wall = time.perf_counter() - t0
                from pairvo.models.train import load_model

                net, _ = load_model(out.run_dir)
            res[name] = {
                **score(net, [transform(s) for s in test], test),
                "train_wall_s": wall,
                "epochs": out.summary["epochs_run"],
                "stop_rule": out.summary["stop"]["rule"],
                "parameters": out.summary["parameters"],
            }
            print(scenario, name, {k: (round(v, 3) if isinstance(v, float) else v) for k, v in res[name].items()})
            ruled = res[name]["with_rules"]
            print("  with the step rule:", {k: round(v, 3) for k, v in ruled.items() if v is not None})
        results["scenarios"][scenario] = res

    # a 1,000-pair sequence, statefully, on one core (the model's own cost; features excluded)
    net = MotionNet(MotionNetConfig(token_dim=train[0].tokens.shape[-1], pair_dim=train[0].pairs.shape[-1])).eval()
    rng = np.random.default_rng(0)
    P, N = 1000, budget
    long = SequenceTensors(
        "long",
        rng.normal(size=(P, N, train[0].tokens.shape[-1])).astype(np.float32),
        np.ones((P, N), bool),
        rng.normal(size=(P, train[0].pairs.shape[-1])).astype(np.float32),
    )
    results["eval_1000_pairs_s_median"] = median_seconds(lambda: predict_sequence(net, long), repeats=5)
    results["goals"] = {
        "t_err_pct_day": 2.0,
        "r_err_deg_per_100m_day": 1.0,
        "t_err_pct_night": 4.0,
        "r_err_deg_per_100m_night": 2.0,
        "train_minutes_per_scenario": 10,
        "eval_1000_pairs_s": 0.2,
    }
    results["corpus"] = corpus_spread()
    write_results("lstm", results)
    return results


if __name__ == "__main__":
    parse_no_options(__doc__)
    main()
