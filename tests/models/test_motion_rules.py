"""pairvo.models.motion_rules: the steps a trajectory composes over pairs whose geometry failed."""

from __future__ import annotations

import numpy as np
import pytest

from pairvo.features.schema import PairStatus
from pairvo.models.feature_spec import PAIR_FEATURES
from pairvo.models.motion_rules import (
    UNSUPPORTED,
    UNSUPPORTED_HALF_LIFE_S,
    StepRule,
    rotation_by_rule,
    trajectory_steps,
    unsupported,
)


def _pairs(statuses: list[PairStatus], dt: float = 0.1) -> np.ndarray:
    pairs = np.zeros((len(statuses), len(PAIR_FEATURES)), np.float32)
    pairs[:, PAIR_FEATURES.index("dt")] = dt
    for k, s in enumerate(statuses):
        pairs[k, PAIR_FEATURES.index(f"status_{s.value}")] = 1.0
    return pairs


def test_a_failed_pair_moves_by_the_last_supported_step_halving_with_time():
    ok, bad = PairStatus.OK, PairStatus.DEGENERATE
    pairs = _pairs([ok, ok, bad, bad, bad, ok, bad], dt=0.25)
    motion = np.tile([0.0, 0.0, 1.0, 0.01, 0.02, 0.03], (7, 1))
    motion[1, :3] = [0.1, 0.0, 2.0]  # the last supported step before the failure
    motion[1, 3:] = [0.0, 0.05, 0.0]  # ... and its rotation (a turn going on)
    motion[2:5] = 9.0  # what the network says over the failed pairs: not used
    pairs[4, PAIR_FEATURES.index("rot_valid")] = 1.0  # a failed pair with a rotation of its own
    steps = trajectory_steps(motion, pairs)
    for k, n in zip((2, 3, 4), (1, 2, 3)):
        np.testing.assert_allclose(steps[k, :3], motion[1, :3] * 0.5 ** (n * 0.25 / UNSUPPORTED_HALF_LIFE_S))
    for k, n in zip((2, 3), (1, 2)):  # no rotation of their own: the last supported one, decaying
        np.testing.assert_allclose(steps[k, 3:], motion[1, 3:] * 0.5 ** (n * 0.25 / UNSUPPORTED_HALF_LIFE_S))
    np.testing.assert_allclose(steps[4, 3:], motion[4, 3:])  # its own rotation stays
    np.testing.assert_allclose(steps[[0, 1, 5], 3:], motion[[0, 1, 5], 3:])
    np.testing.assert_allclose(steps[6], motion[5] * 0.5 ** (0.25 / UNSUPPORTED_HALF_LIFE_S))


def test_after_a_turn_in_place_a_failed_pair_turns_on_and_after_a_stop_it_holds_still():
    rot, bad = PairStatus.PURE_ROTATION, PairStatus.UNREADABLE_FRAME
    pairs = _pairs([PairStatus.OK, rot, bad, PairStatus.NO_MOTION, bad], dt=0.1)
    pairs[1, PAIR_FEATURES.index("rot_valid")] = 1.0
    pairs[1, [PAIR_FEATURES.index(c) for c in ("e_rx", "e_ry", "e_rz")]] = [0.0, 0.03, 0.0]
    steps = trajectory_steps(np.full((5, 6), 0.5), pairs)
    np.testing.assert_allclose(steps[2], [0, 0, 0, 0, 0.03 * 0.5 ** (0.1 / UNSUPPORTED_HALF_LIFE_S), 0], atol=1e-9)
    assert steps[4].tolist() == [0.0] * 6


@pytest.mark.parametrize("before", [PairStatus.NO_MOTION, PairStatus.PURE_ROTATION, None])
def test_after_a_stop_a_turn_in_place_or_from_the_start_a_failed_pair_does_not_move(before):
    statuses = [PairStatus.OK, before, PairStatus.TOO_FEW_INLIERS] if before else [PairStatus.TOO_FEW_MATCHES]
    motion = np.full((len(statuses), 6), 0.5)
    steps = trajectory_steps(motion, _pairs(statuses))
    assert steps[-1, :3].tolist() == [0.0, 0.0, 0.0]
    if before is not PairStatus.PURE_ROTATION:  # (a turn in place goes on turning: above)
        assert steps[-1, 3:].tolist() == [0.0, 0.0, 0.0]


def test_a_stream_stepped_pair_by_pair_gets_the_steps_of_the_whole_sequence():
    rng = np.random.default_rng(0)
    statuses = [PairStatus.OK, *UNSUPPORTED, PairStatus.OK, PairStatus.NO_MOTION, PairStatus.DEGENERATE]
    pairs = _pairs(statuses, dt=0.1)
    motion = rng.normal(size=(len(statuses), 6))
    assert unsupported(pairs).sum() == len(UNSUPPORTED) + 1
    rule = StepRule()
    streamed = np.array([rule.steps(m, p) for m, p in zip(motion, pairs)])
    np.testing.assert_array_equal(streamed, trajectory_steps(motion, pairs))


def test_the_rule_gives_the_rotation_of_failed_pairs_without_one_of_their_own():
    pairs = _pairs([PairStatus.OK, PairStatus.DEGENERATE, PairStatus.UNREADABLE_FRAME, PairStatus.PURE_ROTATION])
    pairs[[0, 2, 3], PAIR_FEATURES.index("rot_valid")] = 1.0
    assert rotation_by_rule(pairs).tolist() == [False, True, False, False]
    assert rotation_by_rule(pairs[1]).item() is True
