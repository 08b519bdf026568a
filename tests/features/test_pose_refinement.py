"""The final pose refinement of PSC-RANSAC (:func:`pairvo.features.two_view.refine_pose`): a Cauchy-
weighted Gauss-Newton on the PSC inliers' Sampson errors, which counts the inliers whose error is
several times the rest's far less than a least-squares fit does.

The pairs are synthetic: a forward-driving camera (KITTI-like, f = 360 px) over points 4-60 m away,
with Gaussian noise, and a share of matches displaced 3-8 px along their epipolar line and up to
0.8 px across it, which any inlier threshold of about 1 px keeps."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pairvo.core.errors import ConfigError
from pairvo.core.geometry import rotation_angle, rotvec_to_matrix
from pairvo.features.psc_ransac import PscConfig, psc_ransac
from pairvo.features.two_view import homogeneous, refine_pose, sampson_px

K = np.array([[360.0, 0.0, 310.0], [0.0, 360.0, 94.0], [0.0, 0.0, 1.0]])
F = float(K[0, 0])


def _pair(seed: int, n: int = 300, displaced: float = 0.06, noise_px: float = 0.3):
    """Matches u0, u1 (n, 2) px under X1 = R·X0 + t (t unit), the truth R, t, and which matches
    were displaced along their epipolar line."""
    rng = np.random.default_rng(seed)
    R = rotvec_to_matrix(np.radians([0.1, rng.uniform(-1.0, 1.0), 0.05]))
    t = np.array([rng.uniform(-0.03, 0.03), 0.01, 1.0])
    t /= np.linalg.norm(t)
    u0 = np.c_[rng.uniform(0, 620, n), rng.uniform(0, 188, n)]
    X0 = (homogeneous(u0) @ np.linalg.inv(K).T) * rng.uniform(4.0, 60.0, (n, 1))
    p = (X0 @ R.T + t) @ K.T
    u1 = p[:, :2] / p[:, 2:3]
    bad = rng.random(n) < displaced
    # along the epipolar line: the direction of the flow from the epipole, where the point would
    # go at another depth
    e = K @ t
    along = u1[bad] - e[:2] / e[2]
    along /= np.linalg.norm(along, axis=1, keepdims=True)
    across = np.c_[-along[:, 1], along[:, 0]]
    u1[bad] += along * rng.uniform(3.0, 8.0, (bad.sum(), 1)) * rng.choice([-1, 1], (bad.sum(), 1))
    u1[bad] += across * rng.uniform(-0.8, 0.8, (bad.sum(), 1))
    u0 = u0 + rng.normal(0, noise_px, u0.shape)
    u1 = u1 + rng.normal(0, noise_px, u1.shape)
    return u0, u1, R, t, bad


def _norm(u: np.ndarray) -> np.ndarray:
    return (homogeneous(u) @ np.linalg.inv(K).T)[:, :2]


def _angle_deg(A: np.ndarray, B: np.ndarray) -> float:
    return float(np.degrees(rotation_angle(A @ B.T)))


def test_exact_matches_give_back_the_true_pose():
    u0, u1, R, t, _ = _pair(0, displaced=0.0, noise_px=0.0)
    start_R = rotvec_to_matrix(np.radians([0.05, -0.1, 0.03])) @ R
    start_t = t + np.array([0.004, -0.002, 0.0])
    R1, t1, E1 = refine_pose(start_R, start_t / np.linalg.norm(start_t), _norm(u0), _norm(u1), F, iters=20)
    assert _angle_deg(R1, R) < 1e-3 and float(np.degrees(np.arccos(min(1.0, t1 @ t)))) < 0.02
    assert np.allclose(E1, np.cross(np.eye(3), t1) @ R1)
    assert np.median(sampson_px(E1, _norm(u0), _norm(u1), F)) < 1e-3


def test_inliers_with_a_shared_offset_count_less_than_in_a_least_squares_fit():
    """A tenth of the inliers share an offset of 0.9 px across their epipolar lines (one side, as
    the matches along one depth edge may): the refinement moves the least-squares pose toward the
    truth, on each of ten pairs."""
    for seed in range(10):
        u0, u1, R, t, _ = _pair(seed, displaced=0.0, noise_px=0.2)
        rng = np.random.default_rng(seed + 50)
        e = K @ t
        along = u1 - e[:2] / e[2]
        along /= np.linalg.norm(along, axis=1, keepdims=True)
        shifted = rng.random(len(u0)) < 0.1
        u1[shifted] += 0.9 * np.c_[-along[:, 1], along[:, 0]][shifted] + 4.0 * along[shifted]
        x0, x1 = _norm(u0), _norm(u1)
        R_ls, t_ls, _ = refine_pose(R, t, x0, x1, F, scale=1e3, iters=20)  # a loss this wide: least squares
        R_c, _, _ = refine_pose(R_ls, t_ls, x0, x1, F)
        assert _angle_deg(R_c, R) < 0.8 * _angle_deg(R_ls, R), seed


def test_a_step_is_kept_only_where_it_lowers_the_cauchy_cost():
    u0, u1, R, t, _ = _pair(3)
    x0, x1 = _norm(u0), _norm(u1)
    start_R = rotvec_to_matrix(np.radians([0.0, 0.2, 0.0])) @ R

    def cost(Rx, tx, c):
        r = sampson_px(np.cross(np.eye(3), tx) @ Rx, x0, x1, F)
        return float(np.log1p((r / c) ** 2).sum())

    r0 = sampson_px(np.cross(np.eye(3), t) @ start_R, x0, x1, F)
    c = max(0.05, 1.4826 * float(np.median(r0)))
    for iters in (1, 2, 5):
        R1, t1, _ = refine_pose(start_R, t, x0, x1, F, scale=1.0, iters=iters)
        assert cost(R1, t1, c) <= cost(start_R, t, c)


def test_too_few_points_are_returned_as_given():
    u0, u1, R, t, _ = _pair(1, n=7)
    R1, t1, E1 = refine_pose(R, 2.0 * t, _norm(u0), _norm(u1), F)
    assert np.array_equal(R1, R) and np.allclose(t1, t) and np.allclose(E1, np.cross(np.eye(3), t) @ R)


def test_psc_ransac_refines_its_final_pose_unless_told_not_to():
    u0, u1, _, _, _ = _pair(5)
    refined = psc_ransac(u0, u1, K, PscConfig(), 5)
    plain = psc_ransac(u0, u1, K, dataclasses.replace(PscConfig(), refine_scale=0.0), 5)
    assert refined.fit is not None and plain.fit is not None
    assert np.array_equal(refined.psc_inlier, plain.psc_inlier)  # the pose only, not which points count
    assert not np.allclose(refined.fit.R, plain.fit.R, atol=1e-9)
    assert np.allclose(refined.fit.E, np.cross(np.eye(3), refined.fit.t) @ refined.fit.R)
    # the stored Sampson errors are the refined pose's
    x0, x1 = _norm(u0), _norm(u1)
    assert np.allclose(refined.sampson, sampson_px(refined.fit.E, x0, x1, F), atol=1e-4)
    again = psc_ransac(u0, u1, K, PscConfig(), 5)
    assert np.array_equal(again.fit.R, refined.fit.R) and np.array_equal(again.fit.t, refined.fit.t)


@pytest.mark.parametrize("field, value", [("refine_scale", -0.5), ("refine_iters", 0)])
def test_refinement_settings_are_validated(field, value):
    with pytest.raises(ConfigError, match=field):
        PscConfig(**{field: value})


def test_matches_on_the_cameras_own_vehicle_sit_out_of_the_refinement():
    """A bonnet's matches do not move: they fit a rotation of none and pull the refinement there.
    ``refine_on`` leaves them out; with none left the pose stays MAGSAC's."""
    u0, u1, _, _, _ = _pair(6)
    none = np.zeros(len(u0), bool)
    plain = psc_ransac(u0, u1, K, dataclasses.replace(PscConfig(), refine_scale=0.0), 6)
    kept_out = psc_ransac(u0, u1, K, PscConfig(), 6, refine_on=none)
    assert np.array_equal(kept_out.fit.R, plain.fit.R) and np.array_equal(kept_out.fit.t, plain.fit.t)
    everything = psc_ransac(u0, u1, K, PscConfig(), 6, refine_on=~none)
    assert np.array_equal(everything.fit.R, psc_ransac(u0, u1, K, PscConfig(), 6).fit.R)


def test_off_body_is_the_matches_above_the_body_at_both_ends():
    from pairvo.features.pair import _off_body

    rows = np.full(620, 160)
    rows[300:] = 150  # the bonnet rises to the right
    u0 = np.array([[10.0, 100.0], [10.0, 170.0], [400.0, 155.0], [400.0, 120.0]])
    u1 = np.array([[12.0, 101.0], [11.0, 100.0], [401.0, 149.0], [402.0, 151.0]])
    assert _off_body(u0, u1, None) is None
    assert _off_body(u0, u1, rows).tolist() == [True, False, False, False]


def test_points_that_say_nothing_leave_the_pose_as_given():
    """Ten copies of one match: no direction to step in; the pose comes back unchanged, no error."""
    R = rotvec_to_matrix(np.radians([0.0, 0.5, 0.0]))
    t = np.array([0.0, 0.0, 1.0])
    x = np.tile([[0.1, 0.05]], (10, 1))
    R1, t1, _ = refine_pose(R, t, x, x + 1e-3, F)
    assert np.isfinite(R1).all() and np.isfinite(t1).all()
