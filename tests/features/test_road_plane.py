from __future__ import annotations

import numpy as np
import pytest

from core.errors import ConfigError
from core.geometry import rotvec_to_matrix
from features.road_plane import (
    RoadPlaneConfig,
    RoadTracker,
    columns_to_moments,
    fit_road_plane,
    inv_d_for_normal,
    moments_to_columns,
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


def test_moment_columns_round_trip_and_the_tracked_cue():
    x0, x1, R, t, n, _ = _road_scene(4, 1.3, 2.0, 1.0, noise_px=0.2)
    plane = fit_road_plane(x0, x1, R, t, F, RoadPlaneConfig(max_abs_x=5.0), seed=0)
    cols = moments_to_columns(plane.A, plane.b)
    A, b = columns_to_moments({k: np.array([v]) for k, v in cols.items()})
    assert np.allclose(A[0], plane.A) and np.allclose(b[0], plane.b)
    # a sequence of three pairs, the middle one without a plane: NaN there, the tracker carries on
    table = {k: np.array([v, np.nan, v]) for k, v in cols.items()}
    for i, k in enumerate(("road_nx", "road_ny", "road_nz")):
        table[k] = np.array([plane.normal[i], np.nan, plane.normal[i]])
    table["road_n_inliers"] = np.array([40.0, np.nan, 40.0])
    cue = road_cue(table)
    assert np.isnan(cue.step[1]) and np.allclose(cue.normal[1], plane.normal)
    assert cue.step[0] == pytest.approx(plane.inv_d, rel=1e-3) and cue.step[2] == cue.step[0]
    # the smoothed step carries over the pair without a plane, with the inliers behind it
    assert np.allclose(cue.smoothed, cue.step[0]) and list(cue.support) == [40, 40, 80]
    # streaming, one pair per call with a carried tracker, gives the offline numbers
    tracker = RoadTracker()
    steps = [road_cue({k: v[i : i + 1] for k, v in table.items()}, tracker).step[0] for i in range(3)]
    assert np.allclose(steps, cue.step, equal_nan=True)


def test_smoothed_step_is_the_median_of_the_last_valid_steps():
    tr = RoadTracker(step_window=3)
    assert np.isnan(tr.smooth(np.nan, 0)[0])
    got = [tr.smooth(s, 10)[0] for s in (1.0, 3.0, np.nan, 2.0, 10.0, 0.0)]
    assert got == [1.0, 2.0, 2.0, 2.0, 3.0, 3.0]  # windows [1], [1,3], -, [1,3,2], [3,2,10], -


def test_tracker_is_a_running_median():
    tr = RoadTracker(window=3)
    assert tr.update(None) is None
    for tilt in (0.0, 0.02, 0.04, 0.30):
        n = tr.update(np.array([0.0, 1.0, tilt]) / np.hypot(1.0, tilt))
    assert n[2] / n[1] == pytest.approx(0.04, abs=1e-3)  # median of the last three: 0.02, 0.04, 0.30
