from __future__ import annotations

import numpy as np
import pytest

from pairvo.core.errors import ConfigError
from pairvo.core.geometry import rotvec_to_matrix
from pairvo.features.road_plane import (
    MAX_CURVATURE,
    RoadPlaneConfig,
    RoadTracker,
    columns_to_moments,
    distinct_triples,
    fit_road_plane,
    inv_d_for_normal,
    moments_to_columns,
    motion_normals,
    road_cue,
)

F = 700.0


def _road_scene(
    seed: int,
    height_steps: float,
    pitch_deg: float = 0.0,
    roll_deg: float = 0.0,
    clutter: int = 0,
    noise_px: float = 0.0,
    rot=(0.0, 0.01, 0.0),
):
    """Matches of a camera ``height_steps`` steps above a plane tilted by pitch/roll, moving
    forward one unit (``X1 = R X0 + t``), plus ``clutter`` points above the road (cars, kerbs)."""
    rng = np.random.default_rng(seed)
    n = rotvec_to_matrix(np.radians([pitch_deg, 0.0, roll_deg])) @ np.array([0.0, 1.0, 0.0])
    # road points: ground positions ahead, on the plane n·X = h
    k = 150
    X = np.c_[rng.uniform(-4, 4, k), np.zeros(k), rng.uniform(4, 25, k)] * height_steps / 1.5
    X[:, 1] = (height_steps - X[:, 0] * n[0] - X[:, 2] * n[2]) / n[1]
    if clutter:
        C = np.c_[rng.uniform(-4, 4, clutter), np.zeros(clutter), rng.uniform(4, 20, clutter)] * height_steps / 1.5
        C[:, 1] = (height_steps - C[:, 0] * n[0] - C[:, 2] * n[2]) / n[1] - rng.uniform(
            0.2, 0.8, clutter
        ) * height_steps
        X = np.concatenate([X, C])
    R = rotvec_to_matrix(np.asarray(rot))
    t = np.array([0.02, -0.01, -1.0])
    t /= np.linalg.norm(t)
    X1 = X @ R.T + t
    x0, x1 = X[:, :2] / X[:, 2:], X1[:, :2] / X1[:, 2:]
    x0 = x0 + rng.normal(0, noise_px / F, x0.shape)
    x1 = x1 + rng.normal(0, noise_px / F, x1.shape)
    return x0, x1, R, t, n, k


@pytest.mark.parametrize("pitch, roll", [(0.0, 0.0), (2.5, -1.5), (-3.0, 2.0)])
def test_exact_plane_gives_the_step_and_the_normal(pitch, roll):
    x0, x1, R, t, n, _ = _road_scene(0, 1.4, pitch, roll)
    plane = fit_road_plane(x0, x1, R, t, F, RoadPlaneConfig(max_abs_x=5.0), seed=0)
    assert plane is not None
    assert plane.inv_d == pytest.approx(1 / 1.4, rel=1e-6)
    assert np.degrees(np.arccos(np.clip(plane.normal @ n, -1, 1))) < 1e-4
    # the moments refit with the true normal gives the same distance
    assert float(inv_d_for_normal(plane.A, plane.b, n)) == pytest.approx(1 / 1.4, rel=1e-6)


def test_clutter_above_the_road_is_left_out_and_noise_is_tolerated():
    x0, x1, R, t, n, k = _road_scene(1, 1.2, 1.0, 0.5, clutter=60, noise_px=0.3)
    plane = fit_road_plane(x0, x1, R, t, F, RoadPlaneConfig(max_abs_x=5.0, min_y=0.0), seed=3)
    assert plane is not None
    assert plane.inv_d == pytest.approx(1 / 1.2, rel=0.03)
    assert plane.inliers[k:].mean() < 0.1 and plane.inliers[:k].mean() > 0.7
    # the old level-road rule is biased by the same clutter: its points are nearer than the road
    again = fit_road_plane(x0, x1, R, t, F, RoadPlaneConfig(max_abs_x=5.0, min_y=0.0), seed=3)
    assert again.inv_d == plane.inv_d and np.array_equal(again.inliers, plane.inliers)  # deterministic


def test_too_few_road_points_or_a_wall_give_no_plane():
    x0, x1, R, t, _, _ = _road_scene(2, 1.5)
    assert fit_road_plane(x0[:5], x1[:5], R, t, F, RoadPlaneConfig(max_abs_x=5.0)) is None
    # a vertical wall facing the camera: its normal is 90° from down, outside the tilt prior
    rng = np.random.default_rng(0)
    W = np.c_[rng.uniform(-2, 2, 80), rng.uniform(0.3, 1.5, 80), np.full(80, 8.0)]
    W1 = W @ R.T + t
    assert (
        fit_road_plane(W[:, :2] / W[:, 2:], W1[:, :2] / W1[:, 2:], R, t, F, RoadPlaneConfig(max_abs_x=5.0, min_y=0.0))
        is None
    )


def test_config_is_validated():
    with pytest.raises(ConfigError):
        RoadPlaneConfig(max_tilt_deg=0)
    with pytest.raises(ConfigError):
        RoadPlaneConfig(min_points=2)


def test_moment_columns_round_trip():
    x0, x1, R, t, n, _ = _road_scene(4, 1.3, 2.0, 1.0, noise_px=0.2)
    plane = fit_road_plane(x0, x1, R, t, F, RoadPlaneConfig(max_abs_x=5.0), seed=0)
    cols = moments_to_columns(plane.A, plane.b)
    A, b = columns_to_moments({k: np.array([v]) for k, v in cols.items()})
    assert np.allclose(A[0], plane.A) and np.allclose(b[0], plane.b)


def _curved_road_pair(seed: int, height: float, curvature: float, pitch_deg: float, roll_deg: float, yaw=0.004):
    """One pair on a road with vertical curvature κ (1 / step; > 0: the road rises ahead, a sag): the
    camera ``height`` steps above it, its mount pitched/rolled on a body that moves one unit along the
    road under it. → match columns, the pair's columns (``T_t⁻¹ T_{t+1}``) and the road normal."""
    rng = np.random.default_rng(seed)
    mount = rotvec_to_matrix(np.radians([pitch_deg, 0.0, roll_deg]))  # camera axes → body axes
    normal, forward = mount.T @ np.array([0.0, 1.0, 0.0]), mount.T @ np.array([0.0, 0.0, 1.0])
    right = np.cross(normal, forward)
    k = 120
    a, b = rng.uniform(4, 25, k) * height / 1.5, rng.uniform(-3, 3, k) * height / 1.5
    X0 = a[:, None] * forward + b[:, None] * right + (height - 0.5 * curvature * a * a)[:, None] * normal
    R_rel = rotvec_to_matrix(np.array([0.0, yaw, 0.0]))  # X0 = R_rel X1 + c1
    c1 = forward  # the motion, parallel to the road under the camera
    X1 = (X0 - c1) @ R_rel  # R_relᵀ (X0 − c1), row-wise
    x0, x1 = X0[:, :2] / X0[:, 2:], X1[:, :2] / X1[:, 2:]
    m = {"x0": x0[:, 0], "y0": x0[:, 1], "x1": x1[:, 0], "y1": x1[:, 1], "road_inlier": np.ones(k, bool)}
    m["psc_inlier"] = m["road_inlier"]
    plane = fit_road_plane(x0, x1, R_rel.T, -R_rel.T @ c1, F, RoadPlaneConfig(max_abs_x=5.0), seed=0)
    assert plane is not None
    cols = {"status": np.array(["ok"], object), "road_n_inliers": np.array([float(k)])}
    for i, axis in enumerate("xyz"):
        cols[f"e_r{axis}"] = np.array([[0.0, yaw, 0.0][i]])
        cols[f"e_t{axis}"] = np.array([c1[i]])
        cols[f"road_n{axis}"] = np.array([plane.normal[i]])
    return m, cols, normal, plane


@pytest.mark.parametrize("curvature", [0.0, 0.004, -0.004])
def test_curved_road_cue_gives_the_step_where_the_plane_fit_does_not(curvature):
    # κ = ±0.004 per step is a vertical curve of radius 250 steps: an on-ramp's sag, a crest
    m, cols, normal, plane = _curved_road_pair(5, 1.4, curvature, pitch_deg=1.5, roll_deg=-1.0)
    tracker = RoadTracker()
    cue = road_cue(cols, m, np.zeros(len(m["x0"]), np.int64), tracker)
    # exact on a flat road; on a curved one the fitted plane's roll (kept: the motion says nothing
    # of it) is off by as much as the road ahead curves under the chosen inliers (0.4° here, 0.1°
    # with 128 hypotheses), which costs under 0.05 %
    exact = curvature == 0
    assert cue.step[0] == pytest.approx(1 / 1.4, rel=1e-6 if exact else 5e-4)
    assert cue.curvature[0] == pytest.approx(curvature * 1.4, rel=0.01, abs=1e-9)  # κ·h
    assert np.degrees(np.arccos(np.clip(cue.normal[0] @ normal, -1, 1))) < (1e-4 if exact else 0.5)
    if curvature:  # the plane through the road ahead reads the step 5 % off or more
        assert abs(plane.inv_d * 1.4 - 1) > 0.05


def test_road_cue_streams_as_offline_and_tracks_the_curvature():
    pairs = [_curved_road_pair(s, 1.3, c, 1.0, 0.5) for s, c in enumerate((0.002, 0.004, 0.006, 0.006))]
    m = {k: np.concatenate([p[0][k] for p in pairs]) for k in pairs[0][0]}
    idx = np.concatenate([np.full(len(p[0]["x0"]), i) for i, p in enumerate(pairs)])
    cols = {k: np.concatenate([p[1][k] for p in pairs]) for k in pairs[0][1]}
    cols["status"][2] = "degenerate"  # no pose: no step, the smoothed step carries on
    cue = road_cue(cols, m, idx)
    assert np.isnan(cue.step[2]) and cue.smoothed[2] == cue.smoothed[1]
    # the tracked curvature: the median of the measured ones so far (κ·h = 1.3 κ)
    assert np.allclose(cue.curvature, 1.3 * np.array([0.002, 0.003, 0.003, 0.004]), rtol=0.01)
    tracker = RoadTracker()
    one = [
        road_cue(
            {k: v[i : i + 1] for k, v in cols.items()},
            {k: v[idx == i] for k, v in m.items()},
            np.zeros((idx == i).sum(), np.int64),
            tracker,
        )
        for i in range(4)
    ]
    assert np.allclose([c.step[0] for c in one], cue.step, equal_nan=True)
    assert np.allclose([c.smoothed[0] for c in one], cue.smoothed)


def test_motion_normal_is_perpendicular_to_the_motion_and_points_down():
    fitted = np.array([[0.0, 0.999, 0.045], [0.0, -1.0, 0.0]])
    motion = np.array([[0.0, -0.02, 1.0], [0.0, 0.0, 1.0]])
    n = motion_normals(fitted, motion)
    assert abs(n[0] @ motion[0]) < 1e-12 and n[0, 1] > 0 and np.linalg.norm(n[0]) == pytest.approx(1)
    assert np.isnan(n[1]).all()  # pointing up: not a road under the camera


def test_smoothed_step_is_the_median_of_the_last_valid_steps():
    tr = RoadTracker(step_window=3)
    assert np.isnan(tr.smooth(np.nan, 0)[0])
    got = [tr.smooth(s, 10)[0] for s in (1.0, 3.0, np.nan, 2.0, 10.0, 0.0)]
    assert got == [1.0, 2.0, 2.0, 2.0, 3.0, 3.0]  # windows [1], [1,3], -, [1,3,2], [3,2,10], -


def test_tracked_curvature_is_a_clipped_running_median():
    tr = RoadTracker(curvature_window=3)
    assert tr.curvature(np.nan) == 0.0
    got = [tr.curvature(k) for k in (0.001, 0.003, np.nan, 0.002, 1.0)]
    assert got == pytest.approx([0.001, 0.002, 0.002, 0.002, 0.003])  # 1.0 is clipped to MAX_CURVATURE
    assert tr.curvatures[-1] == MAX_CURVATURE


def test_the_photometric_step_is_used_where_measured_with_its_own_curvature_and_sigma():
    """Pair 0 has photometric bins (a sag: they read longer with distance), pair 1 none: the cue
    takes the sweep's curvature-corrected step at pair 0 and the sparse plane's at pair 1, and the
    scale filter weighs each by its own sigma."""
    from pairvo.features.road_photometric import N_BINS, PHOTO_SIGMA_SCALE

    pairs = [_curved_road_pair(s, 1.4, 0.0, 1.0, 0.5) for s in range(2)]
    m = {k: np.concatenate([p[0][k] for p in pairs]) for k in pairs[0][0]}
    idx = np.concatenate([np.full(len(p[0]["x0"]), i) for i, p in enumerate(pairs)])
    cols = {k: np.concatenate([p[1][k] for p in pairs]) for k in pairs[0][1]}
    k, inv_d, dist = 0.003, 0.75, np.array([3.8, 6.2, 10.0])
    for b in range(N_BINS):
        cols[f"road_photo_step{b}"] = np.array([inv_d / (1 - 0.5 * k * dist[b] ** 2), np.nan])
        cols[f"road_photo_dist{b}"] = np.array([dist[b], np.nan])
        cols[f"road_photo_sigma{b}"] = np.array([0.002, np.nan])
    cue = road_cue(cols, m, idx)
    assert list(cue.photometric) == [True, False]
    assert cue.photo_step[0] == pytest.approx(inv_d, rel=0.01)  # the first-order curvature, corrected
    assert cue.step[0] == cue.photo_step[0] and cue.step[1] == pytest.approx(1 / 1.4, rel=1e-6)
    assert cue.sparse_step[0] == pytest.approx(1 / 1.4, rel=1e-6)  # kept apart for the benchmarks
    assert cue.curvature[0] == pytest.approx(k, rel=0.2) and cue.curvature[1] == pytest.approx(0.0, abs=1e-9)
    assert cue.sigma[0] == pytest.approx(PHOTO_SIGMA_SCALE * 0.002 / np.sqrt(3), rel=1e-6)
    assert cue.carried.fused[0] == pytest.approx(cue.step[0])
    assert cue.carried.fused_sigma[0] == pytest.approx(cue.sigma[0])


def test_distinct_triples_are_distinct_in_range_and_uniform():
    rng = np.random.default_rng(0)
    t = distinct_triples(rng, 5, 60000)
    assert t.shape == (60000, 3) and t.min() == 0 and t.max() == 4
    assert (t[:, 0] != t[:, 1]).all() and (t[:, 0] != t[:, 2]).all() and (t[:, 1] != t[:, 2]).all()
    _, counts = np.unique(t, axis=0, return_counts=True)
    assert len(counts) == 60  # every ordered triple of 5, each about 1000 times
    assert counts.min() > 850 and counts.max() < 1150
    again = distinct_triples(np.random.default_rng(3), 3, 8)
    assert np.array_equal(distinct_triples(np.random.default_rng(3), 3, 8), again)  # deterministic


def test_a_road_among_many_mismatches_is_found_whatever_the_draw():
    """20 road matches among 60 mismatches: an all-road triple is 1 draw in 70, so 128 hypotheses
    missed the road now and then (median error 3.3 %, 21 of 40 scenes off by more than 3 %); with
    the default's 1024 the median is 1.6 % (13 of 40 off by more than 3 %)."""
    conf = RoadPlaneConfig(max_abs_x=5.0, min_y=0.0)
    errors = []
    for s in range(40):
        x0, x1, R, t, _, k = _road_scene(100 + s, 1.3, 1.0, 0.5, noise_px=0.3)
        rng = np.random.default_rng(100 + s)
        road, bad = rng.choice(k, 20, replace=False), rng.choice(k, 60, replace=False)
        x1_bad = x1[bad] + rng.normal(0, 8 / F, (60, 2))  # mismatches: scattered about their frame-0 point
        plane = fit_road_plane(np.r_[x0[road], x0[bad]], np.r_[x1[road], x1_bad], R, t, F, conf, seed=s)
        errors.append(abs(plane.inv_d * 1.3 - 1) if plane is not None else np.inf)
    errors = np.array(errors)
    assert np.median(errors) < 0.025 and (errors > 0.03).sum() <= 16
