"""``evaluate``: run a trained model statefully over held-out sequences, write and score trajectories.

Library entry point: :func:`evaluate_model` returns an :class:`EvaluationReport`; each
sequence gets KITTI and TUM trajectory files of the estimate and of the ground truth (composed
from the stored relative motions), scored with the foundation's metrics. The model must predict
metric scale itself: ATE uses SE(3) alignment only.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.atomic import atomic_write_text
from core.errors import InputError
from core.evaluation import TrajectoryMetrics, evaluate_poses
from core.geometry import compose_relative
from core.metrics import Alignment
from core.trajectory_io import Trajectory, write_kitti, write_tum
from features.dataset import read_manifest
from models.checkpoint import check_model_file
from models.data import DEFAULT_CAMERA_HEIGHT, load_split
from models.feature_spec import check_spec
from pipelines.common import guards
from pipelines.common.cli import run as run_cli
from pipelines.common.cli import setup_logging
from pipelines.dataset.presets import refuse_mixed_presets

logger = logging.getLogger("pairvo.evaluate")


@dataclass
class SequenceResult:
    name: str
    scenario: str
    pairs: int
    metrics: TrajectoryMetrics
    seconds: float
    files: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "scenario": self.scenario,
            "pairs": self.pairs,
            "seconds": self.seconds,
            "ms_per_pair": 1e3 * self.seconds / max(self.pairs, 1),
            "files": self.files,
            **self.metrics.to_dict(),
        }


@dataclass
class EvaluationReport:
    run_dir: str
    split: str
    sequences: list[SequenceResult]
    #: metres per camera height for sequences without their own (real footage); rendered ones carry theirs
    camera_height_m: float = DEFAULT_CAMERA_HEIGHT

    def mean(self, key: str) -> float | None:
        vals = [s.to_dict()[key] for s in self.sequences]
        vals = [v for v in vals if v is not None]
        return float(np.mean(vals)) if vals else None

    def to_dict(self) -> dict:
        keys = [
            "t_err_pct",
            "r_err_deg_per_100m",
            "ate_rmse_m",
            "drift_pct",
            "drift_aligned_pct",
            "speed_rmse_mps",
            "rpe_trans_m",
            "rpe_rot_deg",
        ]
        return {
            "run_dir": self.run_dir,
            "split": self.split,
            "camera_height_m": self.camera_height_m,
            "mean": {k: self.mean(k) for k in keys},
            "sequences": [s.to_dict() for s in self.sequences],
        }


def ground_truth_poses(seq) -> np.ndarray:
    """(P+1, 4, 4) ground-truth trajectory rebuilt from the stored relative motions."""
    return compose_relative(seq.target.astype(np.float64))


def _scored_pairs(seq) -> int:
    """How many leading pairs of ``seq`` have ground truth (all of them, unless the source's
    ground truth ended early); InputError when fewer than 2."""
    valid = np.isfinite(seq.target).all(1)
    n = len(valid) if valid.all() else int(np.argmin(valid))
    if n < 2:
        raise InputError(None, f"sequence {seq.name} has ground truth for {n} pair(s); scoring needs 2")
    if n < len(valid):
        logger.warning("%s: ground truth for the first %d of %d pairs only: scored over those", seq.name, n, len(valid))
    return n


def evaluate_sequences(
    net, sequences, out_dir: Path | None = None, alignment: Alignment = Alignment.SE3
) -> list[SequenceResult]:
    """Predict every sequence statefully and score it; writes trajectory files when ``out_dir``."""
    from models.train import predict_sequence  # torch and lightning: not for --help

    results = []
    for seq in sequences:
        if seq.target is None:
            raise InputError(None, f"sequence {seq.name} has no ground truth to evaluate against")
        t0 = time.perf_counter()
        motion = predict_sequence(net, seq)
        seconds = time.perf_counter() - t0
        gt = ground_truth_poses(seq)
        stamps = seq.timestamps if seq.timestamps is not None else np.arange(len(gt)) * 0.1
        scored = _scored_pairs(seq)  # a ground truth shorter than the frames: score where it exists
        motion, gt, stamps = motion[:scored], gt[: scored + 1], np.asarray(stamps)[: scored + 1]
        est = compose_relative(motion)
        metrics = evaluate_poses(gt, est, alignment, stamps)
        files = {}
        if out_dir is not None:
            stem = seq.name.replace("/", "__")
            files = {
                "est_kitti": str(write_kitti(out_dir / f"{stem}.est.kitti.txt", est)),
                "est_tum": str(write_tum(out_dir / f"{stem}.est.tum.txt", Trajectory(est, stamps))),
                "gt_kitti": str(write_kitti(out_dir / f"{stem}.gt.kitti.txt", gt)),
                "gt_tum": str(write_tum(out_dir / f"{stem}.gt.tum.txt", Trajectory(gt, stamps))),
            }
        results.append(SequenceResult(seq.name, seq.scenario, len(seq), metrics, seconds, files))
        logger.info(
            "%s: ATE %.3f m, drift %.2f %%, speed RMSE %.3f m/s",
            seq.name,
            metrics.ate.rmse,
            metrics.drift_pct,
            metrics.speed_rmse_mps or float("nan"),
        )
    return results


def evaluate_model(
    run_dir: str | os.PathLike,
    features: str | os.PathLike,
    split: str = "test",
    scenarios: list[str] | None = None,
    out_dir: str | os.PathLike | None = None,
    camera_height: float = DEFAULT_CAMERA_HEIGHT,
) -> EvaluationReport:
    """Score the model of ``run_dir`` on ``split`` of ``features`` (default: its training scenarios).
    ``camera_height`` (m) is used for pairs whose source does not record its own (real footage)."""
    from models.train import load_model  # torch and lightning: not for --help

    run_dir, features = Path(run_dir), Path(features)
    if not (run_dir / "model.pt").is_file():
        raise InputError(run_dir, "not a run folder (no model.pt); run train-lstm first")
    check_model_file(run_dir)  # "not a pairvo model: …" for garbage, empty or foreign files
    net, meta = load_model(run_dir)
    manifest = read_manifest(features)
    if manifest is None:
        raise InputError(features, "no feature dataset here (no _manifest.json)")
    spec = meta["feature_spec"]
    check_spec(spec, manifest.get("schema_version"), str(features / "_manifest.json"))
    scored = scenarios or meta.get("train_scenarios") or []
    refuse_mixed_presets(manifest, features, scored, [split], "evaluated")  # one model, one preset's features
    if manifest.get("fingerprint") != meta.get("features_fingerprint"):
        raise InputError(
            features / "_manifest.json",
            f"features fingerprint {manifest.get('fingerprint')} differs from the one the model was "
            f"trained on ({meta.get('features_fingerprint')}): extract with the same preset",
        )
    scenarios = scenarios or meta.get("train_scenarios")
    if scenarios is None:
        raise InputError(
            run_dir, "the model records no train_scenarios: name the scenarios to evaluate on (--scenario)"
        )
    seqs = load_split(features, scenarios, split, spec["tokens_per_pair"], camera_height)
    if not seqs:
        raise InputError(features, f"no {split!r} sequences of scenario(s) {scenarios}")
    out = Path(out_dir) if out_dir is not None else run_dir / f"eval-{split}"
    out.mkdir(parents=True, exist_ok=True)
    report = EvaluationReport(str(run_dir), split, evaluate_sequences(net, seqs, out), float(camera_height))
    atomic_write_text(out / "metrics.json", json.dumps(report.to_dict(), indent=2) + "\n")
    return report


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="evaluate",
        description="Evaluate a trained pairvo model on held-out "
        "sequences: trajectories (KITTI + TUM files) and their metrics.",
    )
    p.add_argument("run_dir", type=Path, help="a train-lstm run folder")
    p.add_argument("--features", type=Path, required=True, help="the feature dataset")
    p.add_argument("--split", default="test")
    p.add_argument("--scenario", action="append", help="scenario(s) to evaluate on (default: the model's)")
    p.add_argument("--out", type=Path, help="output folder (default RUN_DIR/eval-SPLIT)")
    p.add_argument(
        "--camera-height",
        type=guards.positive_float,
        default=DEFAULT_CAMERA_HEIGHT,
        metavar="M",
        help="camera height above the road (m) for sequences that do not record their own, e.g. "
        "real footage (default %(default)s, KITTI's car); rendered sequences carry theirs",
    )
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _main(args) -> int:
    setup_logging(args.verbose)
    guards.refuse_output_among_inputs(args.out, [args.run_dir, args.run_dir / "model.pt", args.features])
    report = evaluate_model(args.run_dir, args.features, args.split, args.scenario, args.out, args.camera_height)
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
        return 0
    print(f"{'sequence':<28} {'pairs':>5} {'ATE m':>8} {'drift %':>8} {'t_err %':>8} {'speed RMSE':>10}")
    for s in report.sequences:
        m = s.metrics
        t_err = "n/a" if m.kitti is None else f"{m.kitti.t_err_pct:.2f}"
        print(f"{s.name:<28} {s.pairs:>5} {m.ate.rmse:>8.3f} {m.drift_pct:>8.2f} {t_err:>8} {m.speed_rmse_mps:>10.3f}")
    print(
        "drift %: final position error of the estimate anchored at the first ground-truth pose, no alignment, "
        "in % of the ground-truth path length"
    )
    print(f"trajectories and metrics.json in {Path(report.sequences[0].files['est_kitti']).parent}")
    return 0


def cli(argv=None) -> int:
    return run_cli(build_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
