from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pairvo.core.geometry import rotation_angle, rotvec_to_matrix
from pairvo.features.clustering import density_peaks
from pairvo.features.psc_ransac import PscConfig, _test_clusters, _unsupported_clusters, psc_ransac
from pairvo.features.road_plane import fit_ground_plane
from pairvo.features.scenes import KITTI_K, make_scene
from pairvo.features.schema import PairStatus
from pairvo.features.two_view import eight_point_design, essential_from_normal, essential_linear, triangulate_depths


def test_density_peaks_finds_two_blobs_and_the_isolated_point():
    rng = np.random.default_rng(0)
    X = np.concatenate([rng.normal(0, 0.1, (60, 2)), rng.normal(5, 0.1, (40, 2)), [[20.0, 20.0]]])
    dp = density_peaks(X, 0.02, 5.0, 0.5, 0.1)
    assert dp.n_clusters == 2
    assert len(set(dp.labels[:60])) == 1 and len(set(dp.labels[60:100])) == 1
    assert dp.labels[0] != dp.labels[60]
    assert dp.labels[100] == -1
    again = density_peaks(X, 0.02, 5.0, 0.5, 0.1)
    assert np.array_equal(again.labels, dp.labels)


def _precision_recall(mask, static):
    tp = (mask & static).sum()
    return tp / max(mask.sum(), 1), tp / static.sum()


def test_psc_is_more_precise_than_plain_ransac_on_scenes_with_moving_objects():
    plain, psc = PscConfig(enabled=False), PscConfig()
    stats = {"plain": [], "psc": []}
    for seed in range(8):
        s = make_scene(seed, object_speed=0.6)
        for name, conf in (("plain", plain), ("psc", psc)):
            r = psc_ransac(s.u0, s.u1, s.K, conf, seed)
            assert r.status is PairStatus.OK
            assert not (r.psc_inlier & ~r.ransac_inlier).any()  # PSC only removes
            assert np.degrees(rotation_angle(r.fit.R.T @ s.R)) < 0.5
            stats[name].append(_precision_recall(r.psc_inlier, s.static))
    p_plain, r_plain = np.mean(stats["plain"], 0)
    p_psc, r_psc = np.mean(stats["psc"], 0)
    assert p_plain < 0.95  # the scenes do fool plain RANSAC
    assert p_psc > p_plain
    assert r_psc > 0.6 * r_plain


def test_deterministic_for_a_seed():
    s = make_scene(3)
    a, b = psc_ransac(s.u0, s.u1, s.K, PscConfig(), 11), psc_ransac(s.u0, s.u1, s.K, PscConfig(), 11)
    assert np.array_equal(a.psc_inlier, b.psc_inlier) and np.array_equal(a.fit.E, b.fit.E)


def test_degenerate_inputs_are_flagged_not_raised():
    s = make_scene(1)
    conf = PscConfig()
    assert psc_ransac(s.u0[:7], s.u1[:7], s.K, conf).status is PairStatus.TOO_FEW_MATCHES
    assert psc_ransac(s.u0, s.u0, s.K, conf).status is PairStatus.NO_MOTION
    # every match on one pixel pair: nothing can be estimated
    same0, same1 = np.tile([[100.0, 100.0]], (50, 1)), np.tile([[110.0, 100.0]], (50, 1))
    assert psc_ransac(same0, same1, s.K, conf).status in (
        PairStatus.DEGENERATE,
        PairStatus.PURE_ROTATION,
        PairStatus.TOO_FEW_INLIERS,
    )
    # collinear matches
    line0 = np.stack([np.linspace(10, 1000, 60), np.full(60, 200.0)], 1)
    r = psc_ransac(line0, line0 + [5.0, 0.0], s.K, conf)
    assert r.status is not PairStatus.OK or r.fit is not None


def test_pure_rotation_is_flagged_with_its_rotation():
    rng = np.random.default_rng(0)
    u0 = np.stack([rng.uniform(0, 1241, 300), rng.uniform(0, 376, 300)], 1)
    R = rotvec_to_matrix(np.array([0.0, np.radians(2.0), 0.0]))
    p = np.c_[u0, np.ones(300)] @ (KITTI_K @ R @ np.linalg.inv(KITTI_K)).T
    u1 = p[:, :2] / p[:, 2:] + rng.normal(0, 0.3, (300, 2))
    r = psc_ransac(u0, u1, KITTI_K, PscConfig())
    assert r.status is PairStatus.PURE_ROTATION
    assert np.degrees(rotation_angle(r.rotation.T @ R)) < 0.05


def test_cluster_tests_never_reject_the_majority():
    # four equal clusters that all "fail" (strict thresholds on noisy matches): the static world
    # is still the majority, so at most half of the points may go
    s = make_scene(2, n_objects=0, false_fraction=0.0, noise_px=0.5)
    x0 = np.c_[s.u0, np.ones(len(s.u0))] @ np.linalg.inv(s.K).T
    x1 = np.c_[s.u1, np.ones(len(s.u1))] @ np.linalg.inv(s.K).T
    labels = (np.arange(len(x0)) % 4).astype(np.int32)
    strict = PscConfig(bias_z=0.0, bias_px=0.0, min_cluster=5)
    bad = _test_clusters(labels, x0[:, :2], x1[:, :2], np.zeros(len(x0), bool), float(s.K[0, 0]), strict)
    assert 0 < bad.sum() < len(bad) / 2
    already = labels == 0
    more = _test_clusters(
        labels, x0[:, :2], x1[:, :2], np.zeros(len(x0), bool), float(s.K[0, 0]), strict, already=already
    )
    assert not (more & already).any() and (more | already).sum() < len(bad) / 2 + 1


def test_leave_one_out_refit_equals_a_refit_without_the_cluster():
    s = make_scene(4, n_objects=0, false_fraction=0.0)
    Ki = np.linalg.inv(s.K)
    x0 = (np.c_[s.u0, np.ones(len(s.u0))] @ Ki.T)[:, :2]
    x1 = (np.c_[s.u1, np.ones(len(s.u1))] @ Ki.T)[:, :2]
    m = np.arange(len(x0)) < 60
    A, T0, T1 = eight_point_design(x0, x1)
    E_down = essential_from_normal(A.T @ A - A[m].T @ A[m], T0, T1)
    E_rest = essential_from_normal(A[~m].T @ A[~m], T0, T1)
    sign = np.sign(np.sum(E_down * E_rest))
    assert np.allclose(E_down, sign * E_rest, atol=1e-8)
    # and the linear estimate itself is close to the true essential matrix
    tx = np.array([[0, -s.t[2], s.t[1]], [s.t[2], 0, -s.t[0]], [-s.t[1], s.t[0], 0]]) / np.linalg.norm(s.t)
    E_true = tx @ s.R
    E_lin = essential_linear(x0, x1)
    sign = np.sign(np.sum(E_lin * E_true))
    assert np.abs(E_lin * sign - E_true / np.linalg.norm(E_true) * np.linalg.norm(E_lin)).max() < 0.05


def _oncoming_scene(seed: int = 0, car_motion: float = 1.0):
    """Forward motion 1 m over a textured road (y = +1.65 m), roadside walls, and a car-sized box
    standing on the road 12 m ahead that drives 1 m towards the camera: parallel to the camera's
    motion, so every one of its matches lies on its epipolar line (two-view consistent)."""
    rng = np.random.default_rng(seed)
    K = KITTI_K

    def project(X):
        p = X @ K.T
        return p[:, :2] / p[:, 2:]

    road = np.stack([rng.uniform(-6, 6, 500), np.full(500, 1.65), rng.uniform(4, 40, 500)], 1)
    walls = np.stack([rng.choice([-8.0, 8.0], 300), rng.uniform(-3, 1.6, 300), rng.uniform(6, 50, 300)], 1)
    static = np.concatenate([road, walls])
    car = np.stack([rng.uniform(-2.5, -0.7, 80), rng.uniform(0.25, 1.6, 80), rng.uniform(12, 16, 80)], 1)
    t = np.array([0.0, 0.0, -1.0])  # X1 = X0 + t: the camera moved 1 m forward
    X0 = np.concatenate([static, car])
    X1 = X0 + t
    X1[len(static) :] += car_motion * t  # the car moved towards the camera (< 0: away)
    u0, u1 = project(X0), project(X1)
    u0 += rng.normal(0, 0.3, u0.shape)
    u1 += rng.normal(0, 0.3, u1.shape)
    is_car = np.r_[np.zeros(len(static), bool), np.ones(len(car), bool)]
    ok = (
        (u0[:, 0] > 0)
        & (u0[:, 0] < 1241)
        & (u0[:, 1] > 0)
        & (u0[:, 1] < 376)
        & (u1[:, 0] > 0)
        & (u1[:, 0] < 1241)
        & (u1[:, 1] > 0)
        & (u1[:, 1] < 376)
    )
    return u0[ok], u1[ok], is_car[ok], X0[ok]


def _support_plane(X, conf: PscConfig):
    """The support stage's plane fit, with the preset's ground settings, seed 0."""
    return fit_ground_plane(X, 0, conf.ground_tol, conf.ground_max_tilt_deg, conf.ground_min_points)


def test_ground_plane_is_recovered_from_triangulated_points():
    rng = np.random.default_rng(1)
    pts = np.stack([rng.uniform(-5, 5, 200), np.full(200, 2.0), rng.uniform(3, 30, 200)], 1)
    pts[:, 1] += rng.normal(0, 0.01, 200)
    clutter = rng.uniform([-5, -2, 3], [5, 1.5, 30], (80, 3))
    plane = _support_plane(np.concatenate([pts, clutter]), PscConfig())
    assert plane is not None and abs(plane.d - 2.0) < 0.02 and plane.n[1] > 0.999
    assert plane.inliers[:200].mean() > 0.95 and plane.inliers[200:].mean() < 0.2
    assert np.allclose(plane.height(np.array([[0.0, 2.0, 10.0], [0.0, 0.0, 10.0]])), [0.0, 1.0], atol=0.02)
    assert _support_plane(pts[:5], PscConfig()) is None


def test_support_stage_rejects_a_vehicle_moving_along_the_line_of_sight():
    u0, u1, is_car, _ = _oncoming_scene()
    conf = PscConfig()
    r = psc_ransac(u0, u1, KITTI_K, dataclasses.replace(conf, ground_support=False), 0)
    assert r.ransac_inlier[is_car].mean() > 0.9  # RANSAC cannot see it
    # the support test on the triangulated points, with the car as one cluster: it floats
    Ki = np.linalg.inv(KITTI_K)
    x0, x1 = (np.c_[u0, np.ones(len(u0))] @ Ki.T)[:, :2], (np.c_[u1, np.ones(len(u1))] @ Ki.T)[:, :2]
    z0, _ = triangulate_depths(r.ransac_fit.R, r.ransac_fit.t, x0, x1)
    X = np.c_[x0, np.ones(len(x0))] * z0[:, None]
    plane = _support_plane(X[u0[:, 1] > 250], conf)
    assert plane is not None and plane.n[1] > 0.99
    labels = np.where(is_car, 1, 0).astype(np.int32)
    labels[(~is_car) & (np.arange(len(u0)) % 7 == 0)] = 2  # a second static cluster
    bad = _unsupported_clusters(labels, X, u0[:, 1], float(KITTI_K[1, 2]), plane, conf, np.zeros(len(u0), bool))
    assert bad[is_car].all() and not bad[~is_car].any()
    # the apparent height of its lowest decile: about half way up to the camera
    assert 0.36 < np.quantile(plane.height(X[is_car]), 0.1) < 0.7
    assert np.abs(np.median(plane.height(X[~is_car & (u0[:, 1] > 250)]))) < 0.05


def test_support_stage_rejects_a_followed_slower_vehicle_that_sinks_below_the_road():
    # the car drives away at half the camera's speed: seen as static it is twice as far, and its
    # lower half sinks under the road
    u0, u1, is_car, _ = _oncoming_scene(car_motion=-0.5)
    conf = PscConfig()
    r = psc_ransac(u0, u1, KITTI_K, dataclasses.replace(conf, ground_support=False), 0)
    Ki = np.linalg.inv(KITTI_K)
    x0, x1 = (np.c_[u0, np.ones(len(u0))] @ Ki.T)[:, :2], (np.c_[u1, np.ones(len(u1))] @ Ki.T)[:, :2]
    z0, _ = triangulate_depths(r.ransac_fit.R, r.ransac_fit.t, x0, x1)
    X = np.c_[x0, np.ones(len(x0))] * z0[:, None]
    plane = _support_plane(X[(u0[:, 1] > 250) & ~is_car], conf)
    assert plane is not None and plane.spread < 0.05
    labels = np.where(is_car, 1, 0).astype(np.int32)
    labels[(~is_car) & (np.arange(len(u0)) % 7 == 0)] = 2
    bad = _unsupported_clusters(labels, X, u0[:, 1], float(KITTI_K[1, 2]), plane, conf, np.zeros(len(u0), bool))
    assert bad[is_car].all() and not bad[~is_car].any()
    no_sink = dataclasses.replace(conf, support_sink=0.0)
    assert not _unsupported_clusters(
        labels, X, u0[:, 1], float(KITTI_K[1, 2]), plane, no_sink, np.zeros(len(u0), bool)
    ).any()


def test_support_settings_are_validated():
    import pytest

    from pairvo.core.errors import ConfigError

    for bad in (
        {"support_float": 0.0},
        {"ground_tol": -1.0},
        {"ground_rows": 1.0},
        {"ground_min_points": 2},
        {"support_sink": -0.1},
    ):
        with pytest.raises(ConfigError):
            PscConfig(**bad)


def test_a_refit_that_explains_its_points_worse_than_ransacs_e_is_dropped():
    """refit_holds keeps a refit at least about as good as RANSAC's E on the same points and
    refuses one that took another solution (here 2° of rotation off, the size seen on renders)."""
    from pairvo.features.psc_ransac import refit_holds
    from pairvo.features.two_view import homogeneous

    s = make_scene(3, n_objects=0, false_fraction=0.0, noise_px=0.3)
    Ki = np.linalg.inv(s.K)
    x0, x1 = (homogeneous(s.u0) @ Ki.T)[:, :2], (homogeneous(s.u1) @ Ki.T)[:, :2]
    skew = lambda v: np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])  # noqa: E731
    true = skew(s.t / np.linalg.norm(s.t)) @ s.R
    off = skew(s.t / np.linalg.norm(s.t)) @ rotvec_to_matrix(np.radians([0.0, 2.0, 0.0])) @ s.R
    f = float(s.K[0, 0])
    assert refit_holds(true, true, x0, x1, f, 0.2)
    assert refit_holds(true, off, x0, x1, f, 0.2)  # a refit better than RANSAC's: kept
    assert not refit_holds(off, true, x0, x1, f, 0.2)  # worse: RANSAC's E stays
    assert refit_holds(off, true, x0, x1, f, 1e9)  # margin off: the refit always wins (as before)


def test_refit_margin_must_not_be_negative():
    from pairvo.core.errors import ConfigError

    with pytest.raises(ConfigError, match="refit_margin"):
        PscConfig(refit_margin=-0.1)
