"""``make demo``: the main job on the built-in default, end to end on what pairvo has so far.

Today's chain (each step a library call, the same the CLIs make):

1. open the real KITTI 06 clip from ``../shared/data`` with the sequence reader and write its
   ground truth as KITTI and TUM trajectory files;
2. score the reference estimates in ``../shared/data/trajectories`` (ORB-SLAM on KITTI 00 with
   SE(3) alignment, monocular ORB-SLAM on TUM fr1/xyz with Sim(3) alignment), with a plot each;
3. write ``summary.json`` and print where everything is.

Later stages (scenario rendering, feature extraction, LSTM training, the scenario report)
join this chain as they land.
"""
from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from .cli import run as run_cli
from .cli import setup_logging
from .errors import InputError
from .evaluate_trajectory import evaluate_trajectories, load_associated
from .geometry import path_lengths
from .plots import plot_trajectory_errors
from .readers import open_sequence
from .trajectory_io import Trajectory, write_kitti, write_tum

logger = logging.getLogger("pairvo.demo")

DEFAULT_SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
DEFAULT_OUT = Path("outputs/demo")

#: (name, ground truth, estimate, format, alignment) of the reference estimates scored.
REFERENCE_ESTIMATES = [
    ("kitti00_orbslam", "trajectories/KITTI_00_gt.txt", "trajectories/KITTI_00_ORB.txt", "kitti", "se3"),
    ("tum_fr1xyz_orbmono", "trajectories/freiburg1_xyz-groundtruth.txt",
     "trajectories/freiburg1_xyz-ORB_kf_mono.txt", "tum", "sim3"),
]


def run_demo(shared: Path = DEFAULT_SHARED, out: Path = DEFAULT_OUT) -> Path:
    """Run the demo chain; returns the path of ``summary.json``."""
    if not shared.is_dir():
        raise InputError(shared, "the shared data folder is missing (expected ../shared/data beside the checkout)")
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"data": "real (KITTI, TUM RGB-D); nothing here is synthetic"}

    clip = open_sequence(f"kitti:{shared / 'kitti/06-clip'}")
    K = clip.intrinsics
    gt = Trajectory(clip.poses, clip.timestamps)
    summary["kitti06_clip"] = {
        "frames": len(clip),
        "image_size": [K.width, K.height],
        "fx": K.fx,
        "path_length_m": float(path_lengths(gt.poses)[-1]),
        "duration_s": float(clip.timestamps[-1] - clip.timestamps[0]),
        "kitti_file": str(write_kitti(out / "kitti06_clip_gt.kitti.txt", gt)),
        "tum_file": str(write_tum(out / "kitti06_clip_gt.tum.txt", gt)),
    }
    logger.info("KITTI 06 clip: %d frames %dx%d, %.1f m", len(clip), K.width, K.height,
                summary["kitti06_clip"]["path_length_m"])

    for name, gt_rel, est_rel, fmt, alignment in REFERENCE_ESTIMATES:
        g, e = load_associated(shared / gt_rel, shared / est_rel, fmt)
        metrics = evaluate_trajectories(g, e, alignment)
        png = plot_trajectory_errors(g.poses, e.poses, alignment, out / f"{name}.png", title=name)
        summary[name] = {**metrics.to_dict(), "plot": str(png)}
        logger.info("%s: ATE %.4f m (%s), drift %.2f %%", name, metrics.ate.rmse, alignment, metrics.drift_pct)

    path = out / "summary.json"
    path.write_text(json.dumps(summary, indent=2) + "\n")
    return path


def _main(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    path = run_demo(args.shared, args.out)
    print(f"demo finished: results in {path.parent.resolve()} (summary: {path.name})")
    return 0


def cli(argv=None) -> int:
    p = argparse.ArgumentParser(prog="pairvo-demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--shared", type=Path, default=DEFAULT_SHARED, help="the shared data folder")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (default outputs/demo)")
    p.add_argument("-v", "--verbose", action="store_true")
    return run_cli(p, _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
