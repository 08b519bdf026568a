from __future__ import annotations

import numpy as np
import pytest

from pairvo.core.geometry import rotvec_to_matrix
from pairvo.features.carried_scale import (
    BIAS_SIGMA,
    BIAS_WALK,
    CARRY_SIGMA,
    GAP_SIGMA,
    MIN_LINKS,
    ROAD_SIGMA,
    ScaleFilter,
    carried_scale,
    point_keys,
)


def _three_frames(seed: int, steps=(1.0, 1.3), noise: float = 0.0, n: int = 80):
    """Static points seen by three cameras moving forward ``steps`` (m), with a little yaw: the match
    columns of pairs 0 → 1 and 1 → 2 (frame 1's keypoints shared, bit for bit, as the feature stage
    detects each frame once), their poses (``T_t⁻¹ T_{t+1}``, unit directions) and validity."""
    rng = np.random.default_rng(seed)
    X = np.c_[rng.uniform(-8, 8, n), rng.uniform(-2, 1.5, n), rng.uniform(6, 40, n)]
    poses = [np.eye(4)]
    for k, step in enumerate(steps):
        rel = np.eye(4)
        rel[:3, :3] = rotvec_to_matrix(np.array([0.0, 0.01 * (k + 1), 0.0]))
        rel[:3, 3] = step * np.array([0.05, -0.01, 1.0]) / np.linalg.norm([0.05, -0.01, 1.0])
        poses.append(poses[-1] @ rel)
    views = []
    for T in poses:
        Xc = (X - T[:3, 3]) @ T[:3, :3]  # world → camera
        views.append((Xc[:, :2] / Xc[:, 2:] + rng.normal(0, noise, (n, 2))).astype(np.float32))
    m = {k: [] for k in ("x0", "y0", "x1", "y1", "psc_inlier")}
    e_r, e_t = [], []
    for p in range(len(steps)):
        a, b = views[p], views[p + 1]
        for key, v in (("x0", a[:, 0]), ("y0", a[:, 1]), ("x1", b[:, 0]), ("y1", b[:, 1])):
            m[key].append(v)
        m["psc_inlier"].append(np.ones(n, bool))
        rel = np.linalg.inv(poses[p]) @ poses[p + 1]
        e_r.append(np.array([0.0, 0.01 * (p + 1), 0.0]))
        e_t.append(rel[:3, 3] / np.linalg.norm(rel[:3, 3]))
    cols = {k: np.concatenate(v) for k, v in m.items()}
    pair_idx = np.repeat(np.arange(len(steps)), n)
    return cols, pair_idx, np.array(e_r), np.array(e_t), np.ones(len(steps), bool)


def test_the_carried_ratio_is_the_ratio_of_consecutive_steps():
    cols, idx, e_r, e_t, valid = _three_frames(0)
    out = carried_scale(cols, idx, e_r, e_t, valid, np.full(2, np.nan), ScaleFilter())
    assert np.isnan(out.log_ratio[0]) and out.links[0] == 0  # nothing before the first pair
    assert out.log_ratio[1] == pytest.approx(np.log(1.3), abs=1e-5)
    assert out.links[1] == 80 and out.sigma[1] < 1e-5


def test_noise_widens_the_ratio_and_unlinked_or_failed_pairs_carry_none():
    cols, idx, e_r, e_t, valid = _three_frames(1, noise=0.3 / 700)
    out = carried_scale(cols, idx, e_r, e_t, valid, np.full(2, np.nan), ScaleFilter())
    assert out.log_ratio[1] == pytest.approx(np.log(1.3), abs=0.01) and out.sigma[1] > 1e-4
    # too few points both pairs keep: no ratio
    few = dict(cols)
    few["psc_inlier"] = np.concatenate([np.arange(80) < MIN_LINKS - 1, np.ones(80, bool)])
    assert np.isnan(carried_scale(few, idx, e_r, e_t, valid, np.full(2, np.nan), ScaleFilter()).log_ratio[1])
    # the first pair failed (no pose): nothing to carry from
    out = carried_scale(cols, idx, e_r, e_t, np.array([False, True]), np.full(2, np.nan), ScaleFilter())
    assert np.isnan(out.log_ratio[1])


def test_the_filter_starts_at_the_road_carries_the_ratio_and_is_causal():
    f = ScaleFilter()
    assert np.isnan(f.update(np.log(1.1), 0.0, np.nan)[0])  # before any road step: nothing
    step, sigma = f.update(np.nan, np.nan, 0.8)
    assert step == pytest.approx(0.8) and sigma == pytest.approx(ROAD_SIGMA)
    # a carried ratio without a road step moves the step by the ratio (less the bias, 0 so far) and
    # widens it by its own uncertainty and the bias's
    step, sigma = f.update(np.log(1.25), 0.0, np.nan)
    assert step == pytest.approx(1.0)
    assert sigma == pytest.approx(np.sqrt(ROAD_SIGMA**2 + CARRY_SIGMA**2 + BIAS_SIGMA**2))
    # a road step pulls it in by the Kalman gain of the log step
    P = f.covariance
    assert P is not None
    F = np.array([[1.0, -1.0], [0.0, 1.0]])
    P = F @ P @ F.T + np.diag([CARRY_SIGMA**2, BIAS_WALK**2])
    step2, _ = f.update(0.0, 0.0, 1.2)
    gain = P[0, 0] / (P[0, 0] + ROAD_SIGMA**2)
    assert np.log(step2) == pytest.approx(gain * np.log(1.2), rel=1e-9)
    assert f.bias < 0  # the road read longer than the ratios carried: they ran low
    # a gap (no ratio) widens the uncertainty by GAP_SIGMA
    _, s_before = f.update(0.0, 0.0, np.nan)
    _, s_gap = f.update(np.nan, np.nan, np.nan)
    assert s_gap == pytest.approx(np.sqrt(s_before**2 + GAP_SIGMA**2))


def test_the_filter_learns_a_biased_carried_ratio():
    """A carried ratio that runs 1 % high per pair on a constant road step: a one-state filter
    would settle at bias / gain above the road; this one learns the bias and follows the road."""
    f = ScaleFilter()
    rng = np.random.default_rng(0)
    for _ in range(300):
        step, _ = f.update(np.log(1.01), 0.002, float(np.exp(rng.normal(0.0, ROAD_SIGMA))))
    assert f.bias == pytest.approx(0.01, abs=0.002)
    assert abs(np.log(step)) < 0.02


def test_streaming_one_pair_at_a_time_equals_the_sequence():
    cols, idx, e_r, e_t, valid = _three_frames(2, steps=(1.0, 1.3))
    road = np.array([0.7, np.nan])
    whole = carried_scale(cols, idx, e_r, e_t, valid, road, ScaleFilter())
    f = ScaleFilter()
    parts = [
        carried_scale(
            {k: v[idx == p] for k, v in cols.items()},
            np.zeros(80, np.int64),
            e_r[p : p + 1],
            e_t[p : p + 1],
            valid[p : p + 1],
            road[p : p + 1],
            f,
        )
        for p in range(2)
    ]
    assert np.allclose([c.fused[0] for c in parts], whole.fused)
    assert whole.fused[1] == pytest.approx(0.7 * 1.3, rel=1e-5)  # the road's scale, carried


def test_point_keys_identify_a_float32_point():
    x = np.array([0.1, 0.1, -0.2], np.float64)
    y = np.array([0.2, 0.2000001, 0.3], np.float64)
    k = point_keys(x, y)
    assert k[0] != k[2] and (k[0] == k[1]) == (np.float32(0.2) == np.float32(0.2000001))
