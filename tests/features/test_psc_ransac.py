from __future__ import annotations

import numpy as np

from features.psc_ransac import PairStatus, PscConfig, density_peaks, psc_ransac
from features.scenes import KITTI_K, make_scene
from pipelines.geometry import rotation_angle, rotvec_to_matrix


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
            assert not (r.psc_inlier & ~r.ransac_inlier).any()      # PSC only removes
            assert np.degrees(rotation_angle(r.fit.R.T @ s.R)) < 0.5
            stats[name].append(_precision_recall(r.psc_inlier, s.static))
    p_plain, r_plain = np.mean(stats["plain"], 0)
    p_psc, r_psc = np.mean(stats["psc"], 0)
    assert p_plain < 0.95                 # the scenes do fool plain RANSAC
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
    assert psc_ransac(same0, same1, s.K, conf).status in (PairStatus.DEGENERATE, PairStatus.PURE_ROTATION,
                                                           PairStatus.TOO_FEW_INLIERS)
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
