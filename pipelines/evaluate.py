"""``evaluate``: run a trained model statefully over held-out sequences, write and score trajectories.

Library entry point: :func:`evaluate_model` returns an :class:`EvaluationReport`; each
sequence gets KITTI and TUM trajectory files of the estimate and of the ground truth (composed
from the stored relative motions), scored with the foundation's metrics. The model must predict
metric scale itself: ATE uses SE(3) alignment only.
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pairvo.core.atomic import atomic_write_text
from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M, KITTI_FRAME_INTERVAL_S
from pairvo.core.errors import InputError
from pairvo.core.evaluation import TrajectoryMetrics, evaluate_poses
from pairvo.core.geometry import compose_relative
from pairvo.core.inputs import Expect, check_input
from pairvo.core.limits import check_camera_height
from pairvo.core.metrics import Alignment, finite_json
from pairvo.core.trajectory_io import Trajectory, write_kitti, write_tum
from pairvo.features.pair_tables import no_sequences, read_manifest
from pairvo.models.checkpoint import check_model_file
from pairvo.models.data import load_split
from pairvo.models.feature_spec import check_spec, features_mismatch
from pairvo.models.motion_rules import trajectory_steps
from pairvo.pipelines.common import guards
from pairvo.pipelines.common.cli import run as run_cli
from pairvo.pipelines.common.cli import setup_logging
from pairvo.pipelines.common.input_options import HEIGHT_DEFAULT_HELP, add_camera_height_option
from pairvo.pipelines.extraction.presets import refuse_mixed_presets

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
    camera_height_m: float = DEFAULT_CAMERA_HEIGHT_M
    #: where ``camera_height_m`` came from: "option" (--camera-height) or "default"
    camera_height_from: str = "default"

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
            "camera_height_from": self.camera_height_from,
            "mean": {k: self.mean(k) for k in keys},
            "sequences": [s.to_dict() for s in self.sequences],
        }


def warn_recorded_heights(sequences, option: float) -> None:
    """Warn for each sequence that records its own camera height (rendered ones: the pairs'
    ``camera_height`` column) differing from ``--camera-height`` ``option``: the recorded one is
    used there, since the sequence's ground truth is in its metres."""
    for seq in sequences:
        heights = seq.height_scale()[:, 0]
        own = heights[np.abs(heights / option - 1.0) > 0.01]
        if len(own):
            logger.warning(
                "%s records its own camera height (%g m): used instead of --camera-height %g, which applies "
                "to sequences without one (real footage)",
                seq.name,
                float(np.median(own)),
                option,
            )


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


def trajectory_files(out_dir: Path, name: str) -> dict[str, Path]:
    """The four trajectory files :func:`evaluate_sequences` writes for sequence ``name``."""
    stem = name.replace("/", "__")
    return {f"{w}_{f}": out_dir / f"{stem}.{w}.{f}.txt" for w in ("est", "gt") for f in ("kitti", "tum")}


def default_out(run_dir: str | os.PathLike, split: str) -> Path:
    """Where ``evaluate`` writes without ``--out``: ``RUN_DIR/eval-SPLIT``."""
    return Path(run_dir) / f"eval-{split}"


def evaluate_outputs(out: Path, sequences) -> list[guards.Output]:
    """Every path an evaluation into ``out`` writes: the folder, metrics.json, each sequence's trajectories."""
    files = [out / "metrics.json", *(p for seq in sequences for p in trajectory_files(out, seq.name).values())]
    return [guards.Output(out, folder=True), *(guards.Output(p, f"--out's {p.name}") for p in files)]


def _dataset_files(features: Path) -> list[Path]:
    """The feature dataset's files (its manifest and Parquet parts): inputs no output may replace."""
    return [features / "_manifest.json", *features.glob("*/*/*/*.parquet")]


def evaluate_sequences(
    net, sequences, out_dir: Path | None = None, alignment: Alignment = Alignment.SE3, model: str | None = None
) -> list[SequenceResult]:
    """Predict every sequence statefully and score it; writes trajectory files when ``out_dir``.
    The motions become steps as streaming makes them (:func:`pairvo.models.motion_rules.trajectory_steps`:
    the pose holds still over pairs without image motion); ``model`` names the model in errors."""
    from pairvo.models.train import predict_sequence  # torch and lightning: not for --help

    results = []
    for seq in sequences:
        if seq.target is None:
            raise InputError(None, f"sequence {seq.name} has no ground truth to evaluate against")
        t0 = time.perf_counter()
        motion = trajectory_steps(predict_sequence(net, seq), seq.pairs, model, heights=seq.height_scale()[:, 0])
        seconds = time.perf_counter() - t0
        gt = ground_truth_poses(seq)
        stamps = seq.timestamps if seq.timestamps is not None else np.arange(len(gt)) * KITTI_FRAME_INTERVAL_S
        scored = _scored_pairs(seq)  # a ground truth shorter than the frames: score where it exists
        motion, gt, stamps = motion[:scored], gt[: scored + 1], np.asarray(stamps)[: scored + 1]
        est = compose_relative(motion)
        metrics = evaluate_poses(gt, est, alignment, stamps)
        files = {}
        if out_dir is not None:
            paths = trajectory_files(out_dir, seq.name)
            files = {
                "est_kitti": str(write_kitti(paths["est_kitti"], est)),
                "est_tum": str(write_tum(paths["est_tum"], Trajectory(est, stamps))),
                "gt_kitti": str(write_kitti(paths["gt_kitti"], gt)),
                "gt_tum": str(write_tum(paths["gt_tum"], Trajectory(gt, stamps))),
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
    camera_height_m: float | None = None,
) -> EvaluationReport:
    """Score the model of ``run_dir`` on ``split`` of ``features`` (default: its training scenarios).
    ``camera_height_m`` (m; None: 1.65, KITTI's car) is used for pairs whose source does not record its
    own (real footage); a rendered sequence is scored at its own recorded height, the one its ground
    truth is in (a warning says so when ``camera_height_m`` differs)."""
    from pairvo.models.train import load_model  # torch and lightning: not for --help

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
    scored_scenarios = scenarios or meta.get("train_scenarios") or []
    # one model, one preset's features
    refuse_mixed_presets(manifest, features, scored_scenarios, [split], "evaluated")
    scenarios = scenarios or meta.get("train_scenarios")
    if scenarios is None:
        raise InputError(
            run_dir, "the model records no train_scenarios: name the scenarios to evaluate on (--scenario)"
        )
    scored = [e for e in manifest.get("sequences", []) if e.get("scenario") in scenarios and e.get("split") == split]
    why = features_mismatch(meta, manifest, scored)
    if why is not None:
        preset = (meta.get("feature_config") or {}).get("name")
        raise InputError(
            features / "_manifest.json",
            f"the model cannot be scored on these features: {why}; extract with the model's preset"
            + (f" (extract-features --preset {preset})" if preset else ""),
        )
    fallback = (
        DEFAULT_CAMERA_HEIGHT_M if camera_height_m is None else check_camera_height(camera_height_m, "--camera-height")
    )
    seqs = load_split(features, scenarios, split, spec["tokens_per_pair"], fallback)
    if camera_height_m is not None:
        warn_recorded_heights(seqs, fallback)
    if not seqs:
        raise no_sequences(features, split, list(scenarios))
    out = Path(out_dir) if out_dir is not None else default_out(run_dir, split)
    inputs = [*guards.model_files(run_dir), features, *_dataset_files(features)]
    guards.check_outputs(evaluate_outputs(out, seqs), inputs)
    out.mkdir(parents=True, exist_ok=True)
    results = evaluate_sequences(net, seqs, out, model=str(run_dir))
    origin = "default" if camera_height_m is None else "option"
    report = EvaluationReport(str(run_dir), split, results, fallback, origin)
    atomic_write_text(out / "metrics.json", finite_json(report.to_dict()) + "\n")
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
    add_camera_height_option(
        p,
        f"for sequences that do not record their own, e.g. real footage (default {HEIGHT_DEFAULT_HELP}); "
        "rendered sequences are scored at their own",
    )
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _main(args) -> int:
    setup_logging(args.verbose)
    if os.path.lexists(args.run_dir):  # a file is no run folder (the default --out goes inside it)
        check_input(args.run_dir, Expect.FOLDER, "RUN_DIR (a train-lstm run folder)")
    out = args.out if args.out is not None else default_out(args.run_dir, args.split)
    guards.check_outputs([guards.Output(out, folder=True)], [*guards.model_files(args.run_dir), args.features])
    report = evaluate_model(args.run_dir, args.features, args.split, args.scenario, args.out, args.camera_height_m)
    if args.json:
        print(finite_json(report.to_dict()))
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
