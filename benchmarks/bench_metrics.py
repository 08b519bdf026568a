"""Trajectory metrics: pairvo against evo on KITTI 00 (4,541 poses), in the same process.

Accuracy: the SE(3)-aligned ATE and the per-frame RPE must agree with evo's.
Speed: median wall time of one full evaluation (ATE with SE(3) alignment + RPE translation and
rotation), evo's APE+RPE being the baseline; pairvo also computes the KITTI segment errors in it.
"""

from __future__ import annotations

import copy

from benchmarks.common import SHARED_DATA, median_seconds, parse_no_options, write_results
from pairvo.core.evaluation import evaluate_poses
from pairvo.core.metrics import Alignment
from pairvo.pipelines.evaluate_trajectory import load_associated


def main() -> dict:
    from evo.core import metrics as evo_metrics
    from evo.tools import file_interface

    gt_path = SHARED_DATA / "trajectories/KITTI_00_gt.txt"
    est_path = SHARED_DATA / "trajectories/KITTI_00_ORB.txt"
    gt, est = load_associated(gt_path, est_path, "kitti")
    ref = file_interface.read_kitti_poses_file(str(gt_path))
    raw = file_interface.read_kitti_poses_file(str(est_path))

    def evo_eval():
        e = copy.deepcopy(raw)
        e.align(ref, correct_scale=False)
        out = {}
        ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
        ape.process_data((ref, e))
        out["ate"] = ape.get_statistic(evo_metrics.StatisticsType.rmse)
        for key, rel in [
            ("rpe_t", evo_metrics.PoseRelation.translation_part),
            ("rpe_r", evo_metrics.PoseRelation.rotation_angle_deg),
        ]:
            rpe = evo_metrics.RPE(rel, delta=1, delta_unit=evo_metrics.Unit.frames)
            rpe.process_data((ref, e))
            out[key] = rpe.get_statistic(evo_metrics.StatisticsType.rmse)
        return out

    def ours():
        return evaluate_poses(gt.poses, est.poses, Alignment.SE3)

    t_evo = median_seconds(evo_eval, repeats=5)
    t_ours = median_seconds(ours, repeats=5)
    ref_vals, m = evo_eval(), ours()
    rel = lambda a, b: abs(a - b) / abs(b)  # noqa: E731
    results = {
        "data": "KITTI 00 ground truth vs ORB-SLAM estimate (real), 4541 poses",
        "pairvo_seconds_median": t_ours,
        "evo_seconds_median": t_evo,
        "speed_ratio_evo_over_pairvo": t_evo / t_ours,
        "ate_rmse_m": {"pairvo": m.ate.rmse, "evo": ref_vals["ate"], "rel_diff": rel(m.ate.rmse, ref_vals["ate"])},
        "rpe_trans_m": {
            "pairvo": m.rpe_trans.rmse,
            "evo": ref_vals["rpe_t"],
            "rel_diff": rel(m.rpe_trans.rmse, ref_vals["rpe_t"]),
        },
        "rpe_rot_deg": {
            "pairvo": m.rpe_rot_deg.rmse,
            "evo": ref_vals["rpe_r"],
            "rel_diff": rel(m.rpe_rot_deg.rmse, ref_vals["rpe_r"]),
        },
        "kitti_t_err_pct": m.kitti.t_err_pct,
        "kitti_r_err_deg_per_100m": m.kitti.r_err_deg_per_100m,
    }
    write_results("metrics", results)
    return results


if __name__ == "__main__":
    parse_no_options(__doc__)
    main()
