import numpy as np
import pytest

from pairvo.core.evaluation import evaluate_poses
from pairvo.core.geometry import compose_relative, pose_from_6dof
from pairvo.core.metrics import (
    Alignment,
    align,
    anchor_to_first,
    final_drift_pct,
    kitti_segment_errors,
    rpe_pairs,
    speed_rmse,
    umeyama,
)
from pairvo.pipelines.evaluate_trajectory import evaluate_files, load_associated

evo_metrics = pytest.importorskip("evo.core.metrics")
from evo.core import sync
from evo.tools import file_interface


def _evo_ape_rmse(ref, est, correct_scale):
    est.align(ref, correct_scale=correct_scale)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return ape.get_statistic(evo_metrics.StatisticsType.rmse)


def test_se3_ate_agrees_with_evo_on_kitti_00(shared_data):
    gt, est = shared_data / "trajectories/KITTI_00_gt.txt", shared_data / "trajectories/KITTI_00_ORB.txt"
    ours = evaluate_files(gt, est, "kitti", Alignment.SE3)
    ref = _evo_ape_rmse(
        file_interface.read_kitti_poses_file(str(gt)),
        file_interface.read_kitti_poses_file(str(est)),
        correct_scale=False,
    )
    assert ours.n_poses == 4541
    assert ours.ate.rmse == pytest.approx(ref, rel=1e-6)


def test_sim3_ate_agrees_with_evo_on_tum_fr1_xyz(shared_data):
    gt = shared_data / "trajectories/freiburg1_xyz-groundtruth.txt"
    est = shared_data / "trajectories/freiburg1_xyz-ORB_kf_mono.txt"
    ours = evaluate_files(gt, est, "tum", Alignment.SIM3, max_diff=0.01)
    ref_traj, est_traj = sync.associate_trajectories(
        file_interface.read_tum_trajectory_file(str(gt)),
        file_interface.read_tum_trajectory_file(str(est)),
        max_diff=0.01,
    )
    assert ours.n_poses == ref_traj.num_poses
    assert ours.ate.rmse == pytest.approx(_evo_ape_rmse(ref_traj, est_traj, correct_scale=True), rel=1e-6)
    assert ours.kitti is None  # 4.6 m of hand-held motion: no 100 m segment


def test_rpe_agrees_with_evo(shared_data):
    gt, est = load_associated(
        shared_data / "trajectories/KITTI_00_gt.txt", shared_data / "trajectories/KITTI_00_ORB.txt", "kitti"
    )
    ours = evaluate_poses(gt.poses, est.poses, Alignment.NONE)
    ref = file_interface.read_kitti_poses_file(str(shared_data / "trajectories/KITTI_00_gt.txt"))
    es = file_interface.read_kitti_poses_file(str(shared_data / "trajectories/KITTI_00_ORB.txt"))
    for relation, value in [
        (evo_metrics.PoseRelation.translation_part, ours.rpe_trans.rmse),
        (evo_metrics.PoseRelation.rotation_angle_deg, ours.rpe_rot_deg.rmse),
    ]:
        rpe = evo_metrics.RPE(relation, delta=1, delta_unit=evo_metrics.Unit.frames, all_pairs=False)
        rpe.process_data((ref, es))
        assert value == pytest.approx(rpe.get_statistic(evo_metrics.StatisticsType.rmse), rel=1e-6)


def _straight(n, step):
    return compose_relative(np.tile([0, 0, step, 0, 0, 0], (n - 1, 1)))


def _devkit_segment_factor(n, step, lengths=(100, 200, 300, 400, 500, 600, 700, 800)):
    """Mean over the devkit's segments of (distance actually spanned) / L on a straight path.

    A segment of length L ends at the first frame *beyond* L, i.e. floor(L/step)+1 steps later.
    """
    ratios = []
    for first in range(0, n, 10):
        for L in lengths:
            k = int(np.floor(L / step + 1e-9)) + 1
            if first + k < n:
                ratios.append(k * step / L)
    return np.mean(ratios), len(ratios)


def test_kitti_segments_with_known_scale_drift():
    n, step, drift = 1200, 1.0, 0.02  # 1,199 m; the estimate overshoots every metre by 2 %
    gt = _straight(n, step)
    est = _straight(n, step * (1 + drift))
    res = kitti_segment_errors(gt, est)
    factor, count = _devkit_segment_factor(n, step)
    assert res.n_segments == count
    assert res.t_err_pct == pytest.approx(100 * drift * factor, rel=1e-9)
    assert res.r_err_deg_per_100m == pytest.approx(0.0, abs=1e-9)
    assert set(res.per_length) == {100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0}


def test_kitti_segments_with_known_rotation_drift():
    n, step, rate = 1000, 1.0, np.radians(0.01)  # 0.01° of roll per metre, positions exact
    gt = _straight(n, step)
    est = compose_relative(np.tile([0, 0, step, 0, 0, rate * step], (n - 1, 1)))
    np.testing.assert_allclose(est[:, :3, 3], gt[:, :3, 3], atol=1e-9)
    res = kitti_segment_errors(gt, est)
    factor, _ = _devkit_segment_factor(n, step)
    assert res.r_err_deg_per_100m == pytest.approx(0.01 * 100 * factor, rel=1e-6)
    assert res.t_err_pct == pytest.approx(0.0, abs=1e-7)


def test_short_path_has_no_segments_but_a_drift():
    gt = _straight(51, 1.0)  # 50 m
    est = _straight(51, 1.1)
    assert kitti_segment_errors(gt, est) is None
    assert final_drift_pct(gt, est) == pytest.approx(10.0)
    out = evaluate_poses(gt, est, "none", np.arange(51) * 0.1).to_dict()
    assert out["t_err_pct"] is None and out["r_err_deg_per_100m"] is None
    assert out["drift_pct"] == pytest.approx(10.0)
    assert out["speed_rmse_mps"] == pytest.approx(1.0)  # 10 m/s against 11 m/s


def _curvy(n, step=1.0):
    """A path that turns (yaw and a little pitch), so rotations of it are not degenerate."""
    return compose_relative(np.tile([0.05, 0.01, step, 0.002, 0.01, 0.0], (n - 1, 1)))


def test_scale_error_is_anchored_drift_that_sim3_alignment_hides():
    gt = _straight(101, 1.0)  # 100 m straight ahead
    est = _straight(101, 1.1)  # 10 % too long at every step
    m = evaluate_poses(gt, est, "sim3")
    assert m.drift_pct == pytest.approx(10.0, rel=1e-9)
    assert m.drift_aligned_pct == pytest.approx(0.0, abs=1e-9)
    assert m.scale == pytest.approx(1 / 1.1)
    d = m.to_dict()
    assert d["drift_pct"] == pytest.approx(10.0, rel=1e-9) and d["drift_aligned_pct"] < 1e-9
    # the SE(3) fit splits the 10 m final error over the path; drift_pct does not move
    se3 = evaluate_poses(gt, est, "se3")
    assert se3.drift_pct == pytest.approx(10.0, rel=1e-9) and se3.drift_aligned_pct < 6.0


def test_anchoring_removes_a_rotation_of_the_whole_estimate_about_its_first_pose():
    gt = _curvy(120)
    R = pose_from_6dof([0, 0, 0, 0.2, -0.5, 0.1])  # the same shape, rotated about the first pose
    est = R @ gt
    assert np.linalg.norm(est[-1, :3, 3] - gt[-1, :3, 3]) > 10.0  # raw: far apart
    np.testing.assert_allclose(anchor_to_first(gt, est), gt, atol=1e-9)
    assert final_drift_pct(gt, est) == pytest.approx(0.0, abs=1e-9)
    assert final_drift_pct(gt, est, anchored=False) > 5.0
    assert evaluate_poses(gt, est, "none").drift_pct == pytest.approx(0.0, abs=1e-9)


def test_anchored_drift_does_not_depend_on_where_the_estimate_starts():
    gt = _curvy(80)
    est = compose_relative(np.tile([0.06, 0.0, 1.05, 0.0, 0.012, 0.001], (79, 1)))  # drifting
    start = pose_from_6dof([12.0, -3.0, 40.0, 0.3, 1.2, -0.4])
    moved = start @ est  # the same estimate, begun from another first pose
    expected = final_drift_pct(gt, est)
    assert expected > 1.0
    assert final_drift_pct(gt, moved) == pytest.approx(expected, rel=1e-9)
    assert evaluate_poses(gt, moved, "se3").drift_pct == pytest.approx(expected, rel=1e-9)
    # and the GT itself may start anywhere too: only relative motion and path length matter
    gstart = pose_from_6dof([-5.0, 1.0, 2.0, 0.0, -0.7, 0.2])
    assert final_drift_pct(gstart @ gt, moved) == pytest.approx(expected, rel=1e-9)


def test_umeyama_recovers_a_similarity():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(50, 3))
    R = pose_from_6dof([0, 0, 0, 0.3, -0.2, 1.0])[:3, :3]
    dst = 2.5 * src @ R.T + [1.0, -2.0, 3.0]
    sim = umeyama(src, dst, with_scale=True)
    np.testing.assert_allclose(sim.rotation, R, atol=1e-10)
    assert sim.scale == pytest.approx(2.5)
    est = pose_from_6dof(np.concatenate([src, np.zeros((50, 3))], 1))
    gt = pose_from_6dof(np.concatenate([dst, np.zeros((50, 3))], 1))
    aligned, _ = align(gt, est, "sim3")
    np.testing.assert_allclose(aligned[:, :3, 3], dst, atol=1e-9)


def test_rpe_pairs_by_distance_and_speed():
    gt = _straight(11, 0.5)
    i, j = rpe_pairs(gt, 2.0, "meters")
    assert (j - i == 4).all() and len(i) == 7
    assert speed_rmse(gt, gt, np.arange(11) * 0.1) == 0.0
    with pytest.raises(ValueError):
        rpe_pairs(gt, 0, "frames")


# ---------------------------------------------------------------- the paper's per-pair figures


def _steps(n, step, yaw_deg=0.0):
    """n−1 equal pairs: ``step`` m forward and ``yaw_deg`` of yaw (about the camera's y axis)."""
    return compose_relative(np.tile([0, 0, step, 0, np.radians(yaw_deg), 0], (n - 1, 1)))


def test_paper_translation_figure_of_a_constant_overshoot():
    from pairvo.core.metrics import paper_errors

    gt = _curvy(60)
    rel = np.tile([0.05, 0.01, 1.0, 0.002, 0.01, 0.0], (59, 1))
    rel[:, :3] *= 1.1  # every step 10 % too long, rotations exact
    p = paper_errors(gt, compose_relative(rel))
    assert p.t_rmse_pct == pytest.approx(10.0, rel=1e-9)
    assert p.r_rmse_deg == pytest.approx(0.0, abs=1e-9)
    assert (p.n_pairs, p.n_pairs_t) == (59, 59)
    # the figures are relative: no alignment, and where the estimate starts does not matter
    moved = pose_from_6dof([3.0, -1.0, 8.0, 0.4, 1.0, -0.2]) @ compose_relative(rel)
    assert paper_errors(gt, moved).t_rmse_pct == pytest.approx(10.0, rel=1e-9)
    m = evaluate_poses(gt, compose_relative(rel), "sim3", np.arange(60) * 0.1)
    assert m.to_dict()["t_rmse_pct"] == pytest.approx(10.0, rel=1e-9)  # scale as is, even under --align sim3


def test_paper_rotation_figure_of_a_constant_extra_yaw():
    from pairvo.core.metrics import paper_errors

    gt = _steps(41, 1.0, yaw_deg=3.0)
    est = _steps(41, 1.0, yaw_deg=4.0)  # 1° of extra yaw in every pair
    p = paper_errors(gt, est)
    assert p.r_rmse_deg == pytest.approx(1.0, rel=1e-9)
    assert p.t_rmse_pct == pytest.approx(0.0, abs=1e-9)  # the step itself is right in each camera's axes
    # RMSE, not mean: half the pairs 2° off, half exact → sqrt(2) °
    rel = np.tile([0, 0, 1.0, 0, np.radians(3.0), 0], (40, 1))
    rel[::2, 4] += np.radians(2.0)
    assert paper_errors(gt, compose_relative(rel)).r_rmse_deg == pytest.approx(np.sqrt(2.0), rel=1e-9)


def test_paper_translation_skips_pairs_below_the_step_floor():
    from pairvo.core.metrics import MIN_STEP_M, paper_errors

    rel = np.tile([0, 0, 1.0, 0, 0, 0], (10, 1))
    rel[4:6, 2] = 0.0  # standing still for two pairs
    gt = compose_relative(rel)
    est_rel = rel.copy()
    est_rel[:, 2] *= 1.2
    est_rel[4:6, 2] = 0.3  # creeping where the car stands: no % there
    p = paper_errors(gt, compose_relative(est_rel))
    assert (p.n_pairs, p.n_pairs_t, p.min_step_m) == (10, 8, MIN_STEP_M)
    assert p.t_rmse_pct == pytest.approx(20.0, rel=1e-9)
    still = paper_errors(gt, compose_relative(est_rel), mask=np.arange(10) // 2 == 2)
    assert still.t_rmse_pct is None and still.n_pairs == 2 and still.r_rmse_deg == pytest.approx(0.0)
    empty = paper_errors(gt, gt, mask=np.zeros(10, bool))
    assert empty.t_rmse_pct is None and empty.r_rmse_deg is None and empty.n_pairs == 0
    with pytest.raises(ValueError, match="mask"):
        paper_errors(gt, gt, mask=np.zeros(3, bool))


def test_straight_and_turning_pairs_from_the_yaw_rate():
    from pairvo.core.metrics import motion_subset_errors, turning_mask, yaw_changes

    # 20 straight pairs, 10 pairs turning at 15°/s (1.5° a pair at 10 Hz), 10 straight again
    yaw = np.r_[np.zeros(20), np.full(10, 1.5), np.zeros(10)]
    rel = np.zeros((40, 6))
    rel[:, 2], rel[:, 4], rel[:, 3] = 1.0, np.radians(yaw), 0.001  # a little pitch: not yaw
    gt = compose_relative(rel)
    stamps = np.arange(41) * 0.1
    np.testing.assert_allclose(np.degrees(yaw_changes(gt)), yaw, atol=1e-3)
    turning = turning_mask(gt, stamps, 2.0)
    np.testing.assert_array_equal(turning, yaw > 0)
    assert turning_mask(gt, stamps, 20.0).sum() == 0  # 15°/s is straight under a 20°/s threshold
    # the estimate is 10 % long on straight pairs and 1° off in yaw on the turning ones
    est_rel = rel.copy()
    est_rel[~turning, 2] *= 1.1
    est_rel[turning, 4] += np.radians(1.0)
    sub = motion_subset_errors(gt, compose_relative(est_rel), stamps, 2.0)
    assert sub["straight"].t_rmse_pct == pytest.approx(10.0, rel=1e-9) and sub["straight"].n_pairs == 30
    assert sub["straight"].r_rmse_deg == pytest.approx(0.0, abs=1e-9)
    assert sub["turning"].r_rmse_deg == pytest.approx(1.0, rel=1e-6) and sub["turning"].n_pairs == 10
    assert sub["turning"].t_rmse_pct == pytest.approx(0.0, abs=1e-9)
    d = evaluate_poses(gt, compose_relative(est_rel), "se3", stamps, turn_threshold_deg_s=2.0).to_dict()
    assert d["motion_subsets"]["turn_threshold_deg_s"] == 2.0
    assert d["motion_subsets"]["turning"]["n_pairs"] == 10 and d["paper"]["n_pairs"] == 40
    assert evaluate_poses(gt, gt, "none").to_dict()["motion_subsets"] is None  # no timestamps, no yaw rate
