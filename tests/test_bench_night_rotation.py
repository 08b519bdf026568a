"""benchmarks/bench_night_rotation.py: the refits that say where a rotation error comes from, on
matches made here from a known motion."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.bench_night_rotation import (
    VARIANTS,
    angles_from_direction,
    direction_from_angles,
    essential_of_motion,
    pair_rotations,
    rotation_r_err,
    sampson_residuals,
    without_axis_error,
)
from pairvo.core.geometry import rotation_angle, rotvec_to_matrix

K = np.array([[360.0, 0.0, 310.0], [0.0, 360.0, 94.0], [0.0, 0.0, 1.0]])


def _motion() -> np.ndarray:
    """(6,) a forward step with a small turn, as the pairs table gives it: t (3,), rotvec (3,)."""
    return np.array([0.05, 0.01, 1.2, 0.002, 0.012, -0.001])


def _matches(motion: np.ndarray, n: int = 150, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Pixels u0 → u1 (n, 2) of static points 4-60 m in front of camera 0 under ``motion``."""
    rng = np.random.default_rng(seed)
    u0 = np.c_[rng.uniform(20, 600, n), rng.uniform(10, 180, n)]
    X0 = (np.c_[u0, np.ones(n)] @ np.linalg.inv(K).T) * rng.uniform(4, 60, n)[:, None]
    Rm = rotvec_to_matrix(motion[3:])
    X1 = (X0 - motion[:3]) @ Rm  # Rmᵀ (X0 − c), row-wise
    p = X1 @ K.T
    return u0, p[:, :2] / p[:, 2:3]


def _norm(u: np.ndarray) -> np.ndarray:
    return (np.c_[u, np.ones(len(u))] @ np.linalg.inv(K).T)[:, :2]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(rotation_angle(rotvec_to_matrix(a).T @ rotvec_to_matrix(b))))


def test_direction_angles_round_trip():
    d = np.array([0.1, -0.03, 0.99])
    assert np.allclose(direction_from_angles(angles_from_direction(d)), d / np.linalg.norm(d))


def test_the_motion_explains_its_own_matches_and_not_another():
    motion = _motion()
    u0, u1 = _matches(motion)
    x0, x1 = _norm(u0), _norm(u1)
    own = sampson_residuals(essential_of_motion(motion[3:], motion[:3]), x0, x1, K[0, 0])
    other = sampson_residuals(essential_of_motion(motion[3:] + [0, 0.01, 0], motion[:3]), x0, x1, K[0, 0])
    assert np.abs(own).max() < 1e-6
    assert np.median(np.abs(other)) > 0.3  # 0.6° of yaw is far outside the matches


def test_every_refit_finds_the_true_rotation_from_exact_matches():
    motion = _motion()
    u0, u1 = _matches(motion)
    start = motion + np.r_[0.02, 0.0, 0.0, np.radians([0.3, -0.5, 0.2])]  # E's motion, off by half a degree
    found, err = pair_rotations(u0, u1, u1, np.ones(len(u0), bool), K, start, motion, np.random.default_rng(0))
    assert set(found) == set(VARIANTS)
    for name, rotvec in found.items():
        assert _angle_deg(rotvec, motion[3:]) < 1e-4, name
    assert err.shape == (len(u0), 2) and np.abs(err).max() < 1e-9


def test_moving_points_bend_the_refit_until_they_are_left_out():
    motion = _motion()
    u0, u1 = _matches(motion, n=200)
    moving = np.zeros(len(u0), bool)
    moving[:40] = True
    seen = u1.copy()
    seen[moving] += [0.6, 0.0]  # one object sliding sideways by 0.6 px, inside a 1 px threshold
    found, err = pair_rotations(u0, seen, u1, ~moving, K, motion, motion, np.random.default_rng(0))
    assert _angle_deg(found["matches_from_truth"], motion[3:]) > 5e-3
    assert _angle_deg(found["static_matches_from_truth"], motion[3:]) < 1e-4
    assert len(err) == (~moving).sum()


def test_removing_each_axis_of_the_error():
    true = np.array([[0.001, 0.02, -0.002], [0.0, -0.01, 0.0]])
    est = true + np.radians([[0.05, 0.3, -0.1], [0.02, -0.2, 0.04]])
    no_yaw = without_axis_error(est, true, 1)
    for row in range(2):
        err = rotvec_to_matrix(no_yaw[row]) @ rotvec_to_matrix(true[row]).T
        assert abs(err[0, 2] - err[2, 0]) < 1e-12  # the yaw part (about camera y) is gone
    everything = without_axis_error(without_axis_error(no_yaw, true, 0), true, 2)
    assert np.allclose(everything, true, atol=1e-12)


def test_r_err_is_zero_with_the_true_rotations_and_grows_with_a_yaw_bias():
    steps = np.tile([0.0, 0.0, 1.0, 0.0, 0.002, 0.0], (300, 1))  # 300 m with a gentle turn
    assert rotation_r_err(steps, steps[:, 3:]) == pytest.approx(0.0, abs=1e-9)
    biased = steps[:, 3:] + [0.0, np.radians(0.01), 0.0]  # 0.01° a metre: 1° per 100 m
    assert rotation_r_err(steps, biased) == pytest.approx(1.0, rel=0.05)
