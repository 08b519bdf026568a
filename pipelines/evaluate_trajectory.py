"""``evaluate-trajectory``: score an estimated trajectory file against ground truth.

Library entry point: :func:`evaluate_files` returns a :class:`~pairvo.core.evaluation.TrajectoryMetrics`;
the CLI only parses arguments, calls it, and prints a table or JSON.
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path

import numpy as np

from pairvo.core.constants import KITTI_FRAME_INTERVAL_S
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.evaluation import TrajectoryMetrics, evaluate_poses
from pairvo.core.metrics import TURN_THRESHOLD_DEG_S, Alignment, DeltaUnit, finite_json
from pairvo.core.trajectory_io import Trajectory, TrajectoryFormat, associate, parse_format, read_trajectory
from pairvo.pipelines.common import guards
from pairvo.pipelines.common.cli import run as run_cli
from pairvo.pipelines.common.cli import setup_logging

logger = logging.getLogger("pairvo.evaluate_trajectory")


def associate_trajectories(
    gt: Trajectory, est: Trajectory, max_diff: float = 0.01, gt_name: str = "ground truth", est_name: str = "estimate"
) -> tuple[Trajectory, Trajectory]:
    """Pair poses one to one: by timestamp when both have them, else by index (equal lengths).

    By timestamp each pose is used at most once: where several poses of one file have the same
    nearest pose in the other (a ``max_diff`` wider than the gaps), only the closest pair is
    kept, with a warning, so a pose is never scored twice against another."""
    if gt.timestamps is not None and est.timestamps is not None:
        i_gt, i_est = associate(gt.timestamps, est.timestamps, max_diff)
        i_gt, i_est, shared = _one_to_one(i_gt, i_est, np.abs(gt.timestamps[i_gt] - est.timestamps[i_est]))
        if shared:
            logger.warning(
                "%s: %d pose(s) have the same nearest pose in %s as a closer one (within --max-diff %g s): "
                "each pose is paired once, those are left out",
                est_name,
                shared,
                gt_name,
                max_diff,
            )
        if len(i_gt) < 2:
            raise InputError(est_name, _too_few_pairs(len(i_gt), gt.timestamps, est.timestamps, max_diff, gt_name))
        return gt.subset(i_gt), est.subset(i_est)
    if len(gt) != len(est):
        raise InputError(
            est_name, f"has {len(est)} poses but {gt_name} has {len(gt)}; without timestamps poses are paired by index"
        )
    return gt, est


def _one_to_one(i_a: np.ndarray, i_b: np.ndarray, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The pairs ``(i_a[k], i_b[k])`` with each index used once, the closest (smallest ``dt``)
    kept; in their original order. Returns both index arrays and how many pairs were dropped."""
    used_a: set[int] = set()
    used_b: set[int] = set()
    keep = []
    for k in np.argsort(dt, kind="stable"):
        a, b = int(i_a[k]), int(i_b[k])
        if a not in used_a and b not in used_b:
            used_a.add(a)
            used_b.add(b)
            keep.append(k)
    kept = np.sort(np.array(keep, dtype=np.int64))
    return i_a[kept], i_b[kept], len(i_a) - len(kept)


def _too_few_pairs(n: int, gt_t: np.ndarray, est_t: np.ndarray, max_diff: float, gt_name: str) -> str:
    """Why fewer than two poses were paired: the time spans do not overlap (another clock), or the
    spans overlap and ``max_diff`` is below the gaps between the two files' stamps."""
    spans = (
        f"its timestamps span {est_t.min():.6f}–{est_t.max():.6f} s, {gt_name}'s {gt_t.min():.6f}–{gt_t.max():.6f} s"
    )
    overlap = min(gt_t.max(), est_t.max()) - max(gt_t.min(), est_t.min())
    why = (
        "is --max-diff too small?"
        if overlap > 0
        else "the two do not overlap in time (timestamps on another clock, or in other units?)"
    )
    return f"only {n} of its poses pair with one of {gt_name}'s within {max_diff:g} s ({spans}); need at least 2: {why}"


def load_associated(
    gt_path: str | os.PathLike,
    est_path: str | os.PathLike,
    fmt: TrajectoryFormat | str,
    max_diff: float = 0.01,
    gt_times: str | os.PathLike | None = None,
    est_times: str | os.PathLike | None = None,
) -> tuple[Trajectory, Trajectory]:
    """Read both files and pair their poses one to one."""
    fmt = parse_format(fmt)
    gt = read_trajectory(gt_path, fmt, gt_times)
    est = read_trajectory(est_path, fmt, est_times)
    return associate_trajectories(gt, est, max_diff, str(gt_path), str(est_path))


def evaluate_trajectories(
    gt: Trajectory,
    est: Trajectory,
    alignment: Alignment | str = Alignment.NONE,
    rpe_delta: float = 1.0,
    rpe_unit: DeltaUnit | str = DeltaUnit.FRAMES,
    turn_threshold_deg_s: float = TURN_THRESHOLD_DEG_S,
) -> TrajectoryMetrics:
    """Score associated trajectories. Without timestamps, 10 Hz (KITTI) is assumed for speeds
    and yaw rates."""
    stamps = gt.timestamps if gt.timestamps is not None else np.arange(len(gt)) * KITTI_FRAME_INTERVAL_S
    return evaluate_poses(gt.poses, est.poses, alignment, stamps, rpe_delta, rpe_unit, turn_threshold_deg_s)


def evaluate_files(
    gt_path: str | os.PathLike,
    est_path: str | os.PathLike,
    fmt: TrajectoryFormat | str,
    alignment: Alignment | str = Alignment.NONE,
    max_diff: float = 0.01,
    gt_times: str | os.PathLike | None = None,
    est_times: str | os.PathLike | None = None,
    rpe_delta: float = 1.0,
    rpe_unit: DeltaUnit | str = DeltaUnit.FRAMES,
    turn_threshold_deg_s: float = TURN_THRESHOLD_DEG_S,
) -> TrajectoryMetrics:
    """Read, associate and score two trajectory files."""
    gt, est = load_associated(gt_path, est_path, fmt, max_diff, gt_times, est_times)
    return evaluate_trajectories(gt, est, alignment, rpe_delta, rpe_unit, turn_threshold_deg_s)


def metrics_json(m: TrajectoryMetrics) -> str:
    """The metrics as one JSON object, never with a bare NaN or Infinity (:func:`pairvo.core.metrics.finite_json`)."""
    return finite_json(m.to_dict())


def format_table(m: TrajectoryMetrics) -> str:
    """A readable summary table of the metrics."""

    def num(v, unit=""):
        return "n/a (path < 100 m)" if v is None else f"{v:.4f}{unit}"

    def paper(p, what):
        if p is None:
            return "n/a"
        t = "n/a" if p.t_rmse_pct is None else f"{p.t_rmse_pct:.3f} %"
        r = "n/a" if p.r_rmse_deg is None else f"{p.r_rmse_deg:.4f} deg"
        return f"{t} / {r} ({p.n_pairs} {what})"

    rows = [
        ("poses", str(m.n_poses)),
        ("alignment", m.aligned + (f" (scale {m.scale:.4f})" if m.aligned == "sim3" else "")),
        ("path length", f"{m.path_length_m:.2f} m"),
        ("KITTI t_err", num(m.kitti and m.kitti.t_err_pct, " %")),
        ("KITTI r_err", num(m.kitti and m.kitti.r_err_deg_per_100m, " deg/100m")),
        ("paper RMSE translation / rotation per pair", paper(m.paper, "pairs")),
        *[
            (
                f"  {k} pairs (yaw rate {'>' if k == 'turning' else '<='} {m.turn_threshold_deg_s:g} deg/s)",
                paper(v, "pairs"),
            )
            for k, v in (m.motion_subsets or {}).items()
        ],
        ("ATE rmse", f"{m.ate.rmse:.4f} m"),
        ("ATE mean / median / max", f"{m.ate.mean:.4f} / {m.ate.median:.4f} / {m.ate.max:.4f} m"),
        (f"RPE trans rmse (delta {m.rpe_delta:g} {m.rpe_unit})", f"{m.rpe_trans.rmse:.4f} m"),
        (f"RPE rot rmse (delta {m.rpe_delta:g} {m.rpe_unit})", f"{m.rpe_rot_deg.rmse:.4f} deg"),
        ("final drift (anchored, unaligned)", f"{m.drift_pct:.3f} % of distance"),
        (f"final drift after {m.aligned} alignment", f"{m.drift_aligned_pct:.3f} % of distance"),
        ("speed rmse", "n/a" if m.speed_rmse_mps is None else f"{m.speed_rmse_mps:.4f} m/s"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="evaluate-trajectory",
        description="Score an estimated trajectory against ground truth: KITTI devkit t_err/r_err "
        "(paths of 100 m or more), the paper's per-pair RMSE of translation (%) and rotation "
        "(deg), also on straight and turning pairs, ATE, RPE, final drift (estimate anchored at the first "
        "ground-truth pose, unaligned; and after --align) and speed RMSE.",
    )
    p.add_argument("--gt", required=True, type=Path, help="ground-truth trajectory file")
    p.add_argument("--est", required=True, type=Path, help="estimated trajectory file")
    p.add_argument(
        "--format",
        required=True,
        choices=[f.value for f in TrajectoryFormat],
        help="kitti: 12 numbers per row (3x4 pose); tum: 'timestamp tx ty tz qx qy qz qw'",
    )
    p.add_argument(
        "--align",
        default=Alignment.NONE.value,
        choices=[a.value for a in Alignment],
        help="Umeyama alignment of the estimate before position errors (default: none); "
        "drift_pct is always unaligned, drift_aligned_pct uses it. "
        "Use sim3 for monocular methods without metric scale.",
    )
    p.add_argument(
        "--max-diff",
        type=guards.positive_float,
        default=0.01,
        help="TUM: largest timestamp difference (s) for associating poses (default 0.01)",
    )
    p.add_argument("--gt-times", type=Path, help="KITTI: times.txt of the ground truth")
    p.add_argument("--est-times", type=Path, help="KITTI: times.txt of the estimate")
    p.add_argument("--rpe-delta", type=guards.positive_float, default=1.0, help="RPE pair distance (default 1)")
    p.add_argument(
        "--rpe-unit",
        default=DeltaUnit.FRAMES.value,
        choices=[u.value for u in DeltaUnit],
        help="unit of --rpe-delta (default frames)",
    )
    p.add_argument(
        "--turn-threshold",
        type=guards.positive_float,
        default=TURN_THRESHOLD_DEG_S,
        metavar="DEG_S",
        help="ground-truth yaw rate (deg/s) above which a pair counts as turning, for the paper's "
        f"figures on straight and turning pairs (default {TURN_THRESHOLD_DEG_S:g})",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument(
        "--plot", type=guards.output_file, help="also write a PNG: top-down trajectories and error along the path"
    )
    return p


def check_plot_format(path: Path) -> str:
    """The image format of ``path`` (its suffix; none: png), or ConfigError listing the formats
    matplotlib writes: checked before the run, not at the end of it."""
    from matplotlib.backend_bases import FigureCanvasBase  # matplotlib only with --plot

    fmt = path.suffix.lstrip(".").lower() or "png"
    known = sorted(FigureCanvasBase.get_supported_filetypes())
    if fmt not in known:
        raise ConfigError(
            f"--plot {path}: matplotlib cannot write {fmt!r} images; name it with one of: .{', .'.join(known)}"
        )
    return fmt


def _main(args: argparse.Namespace) -> int:
    setup_logging()  # the readers' warnings (rows sorted, repeated timestamps dropped) reach stderr
    if args.plot is not None:
        guards.check_outputs([guards.Output(args.plot, "--plot")], [args.gt, args.est, args.gt_times, args.est_times])
        check_plot_format(args.plot)
    gt, est = load_associated(args.gt, args.est, args.format, args.max_diff, args.gt_times, args.est_times)
    try:
        metrics = evaluate_trajectories(gt, est, args.align, args.rpe_delta, args.rpe_unit, args.turn_threshold)
    except ValueError as exc:  # what the associated poses cannot give (too few, all identical, …)
        raise InputError(args.est, f"cannot be scored against {args.gt}: {exc}") from None
    if args.plot:
        from pairvo.pipelines.common.plots import plot_trajectory_errors  # matplotlib only with --plot

        plot_trajectory_errors(gt.poses, est.poses, args.align, args.plot, title=f"{args.est.name} vs {args.gt.name}")
    if args.json:
        print(metrics_json(metrics))
    else:
        print(format_table(metrics))
        if args.plot:
            print(f"plot written to {args.plot}")
    return 0


def cli(argv=None) -> int:
    return run_cli(build_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
