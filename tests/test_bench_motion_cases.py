"""benchmarks/bench_motion_cases.py's scores: standing motion, speed recovery and rotation RPE."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.bench_motion_cases import score_case
from pairvo.core.geometry import pose_from_6dof


def _trajectory(steps: np.ndarray) -> np.ndarray:
    poses = [np.eye(4)]
    for m in steps:
        poses.append(poses[-1] @ pose_from_6dof(m))
    return np.array(poses)


def test_a_stop_held_still_and_a_late_recovery_are_scored_as_they_happened():
    forward = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    truth = np.array([forward] * 3 + [[0.0] * 6] * 4 + [forward] * 8)  # drive, stand 4 pairs, pull away
    est = truth.copy()
    est[3, 2] = 0.05  # 5 cm invented while standing
    est[7:10, 2] = 0.1  # the pull-away read at a tenth of the speed for 3 pairs (0.3 s at 10 Hz)
    est[:, 4] = 0.001  # 0.057° of yaw too many per frame
    stamps = 0.1 * np.arange(len(truth) + 1)
    out = score_case(_trajectory(est), _trajectory(truth), stamps, est * 2.0)
    assert out["standing"] == {"pairs": 4, "moved_m": pytest.approx(0.05)}
    assert out["recovery_s"]["pull_aways"] == 1 and out["recovery_s"]["worst"] == pytest.approx(0.3)
    assert out["rotation_rpe_deg"]["median"] == pytest.approx(np.degrees(0.001), rel=1e-6)
    assert out["path_m"]["network"] == pytest.approx(2.0 * out["path_m"]["estimated"])
    assert out["path_m"]["true"] == pytest.approx(11.0)


def test_a_speed_that_never_comes_back_has_no_recovery():
    truth = np.array([[0.0] * 6] * 3 + [[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]] * 5)
    est = truth * 0.1
    out = score_case(_trajectory(est), _trajectory(truth), 0.1 * np.arange(9), est)
    assert out["recovery_s"] == {"pull_aways": 1, "worst": None, "each": [None]}
