"""pairvo.models.motion_rules: the steps a trajectory composes over pairs whose geometry failed."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pairvo.features.schema import PairStatus
from pairvo.models.feature_spec import PAIR_FEATURES
from pairvo.models.motion_rules import (
    FUSED_BOUND_LOG_MAX,
    FUSED_BOUND_SIGMAS,
    UNSUPPORTED,
    UNSUPPORTED_HALF_LIFE_S,
    StepRule,
    fused_step_bounds,
    rotation_by_rule,
    trajectory_steps,
    unsupported,
)


def _pairs(statuses: list[PairStatus], dt: float = 0.1, cue: float = 1.0, sigma: float = 1.0) -> np.ndarray:
    """Pair inputs with these statuses; every pair with the fused road step ``cue`` (camera heights) and its
    log uncertainty ``sigma`` (the defaults bound an ok pair's step to 0.37-2.7 camera heights)."""
    pairs = np.zeros((len(statuses), len(PAIR_FEATURES)), np.float32)
    pairs[:, PAIR_FEATURES.index("dt")] = dt
    pairs[:, PAIR_FEATURES.index("road_step_fused")] = cue
    pairs[:, PAIR_FEATURES.index("road_step_fused_sigma")] = sigma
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
    steps = trajectory_steps(motion, pairs, heights=1.0)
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
    steps = trajectory_steps(np.full((5, 6), 0.5), pairs, heights=1.0)
    np.testing.assert_allclose(steps[2], [0, 0, 0, 0, 0.03 * 0.5 ** (0.1 / UNSUPPORTED_HALF_LIFE_S), 0], atol=1e-9)
    assert steps[4].tolist() == [0.0] * 6


@pytest.mark.parametrize("before", [PairStatus.NO_MOTION, PairStatus.PURE_ROTATION, None])
def test_after_a_stop_a_turn_in_place_or_from_the_start_a_failed_pair_does_not_move(before):
    statuses = [PairStatus.OK, before, PairStatus.TOO_FEW_INLIERS] if before else [PairStatus.TOO_FEW_MATCHES]
    motion = np.full((len(statuses), 6), 0.5)
    steps = trajectory_steps(motion, _pairs(statuses), heights=1.0)
    assert steps[-1, :3].tolist() == [0.0, 0.0, 0.0]
    if before is not PairStatus.PURE_ROTATION:  # (a turn in place goes on turning: above)
        assert steps[-1, 3:].tolist() == [0.0, 0.0, 0.0]


def test_a_stream_stepped_pair_by_pair_gets_the_steps_of_the_whole_sequence():
    rng = np.random.default_rng(0)
    statuses = [PairStatus.OK, *UNSUPPORTED, PairStatus.OK, PairStatus.NO_MOTION, PairStatus.DEGENERATE]
    pairs = _pairs(statuses, dt=0.1)
    motion = rng.normal(size=(len(statuses), 6))
    assert unsupported(pairs).sum() == len(UNSUPPORTED) + 1
    pairs[1, PAIR_FEATURES.index("road_step_fused")] = 0.0  # the first failed pair and ...
    pairs[-3, PAIR_FEATURES.index("road_step_fused")] = 0.0  # ... an ok pair without a road cue
    pairs[0, PAIR_FEATURES.index("road_step_fused_sigma")] = 0.01  # a tight cue: the step is bounded
    rule = StepRule()
    streamed = np.array([rule.steps(m, p, heights=1.0) for m, p in zip(motion, pairs)])
    np.testing.assert_array_equal(streamed, trajectory_steps(motion, pairs, heights=1.0))


def test_the_rule_gives_the_rotation_of_failed_pairs_without_one_of_their_own():
    pairs = _pairs([PairStatus.OK, PairStatus.DEGENERATE, PairStatus.UNREADABLE_FRAME, PairStatus.PURE_ROTATION])
    pairs[[0, 2, 3], PAIR_FEATURES.index("rot_valid")] = 1.0
    assert rotation_by_rule(pairs).tolist() == [False, True, False, False]
    assert rotation_by_rule(pairs[1]).item() is True


def test_an_ok_pair_steps_within_the_road_cues_uncertainty_along_its_own_direction():
    """A handheld camera's learned free step of 0.5 m, against a road cue of 1.5 cm: bounded to the cue
    (e^±3σ); a step inside the bound is the network's exactly; heights turn the cue into metres."""
    ok = PairStatus.OK
    pairs = _pairs([ok, ok, ok], cue=0.01, sigma=0.1)
    motion = np.array([[0.0, 0.3, 0.4, 0.01, 0.0, 0.0], [0.0, 0.0, 0.016, 0.0, 0.02, 0.0], [0.0, 0.0, 0.001, 0, 0, 0]])
    rule = StepRule()
    steps = rule.steps(motion, pairs, heights=np.array([1.5, 1.5, 1.5]))
    lo, hi = 0.015 * np.exp(-0.3), 0.015 * np.exp(0.3)
    np.testing.assert_allclose(steps[0, :3], [0.0, 0.6 * hi, 0.8 * hi])  # E's direction, the cue's length
    np.testing.assert_array_equal(steps[1], motion[1])  # 1.6 cm: inside, untouched
    np.testing.assert_allclose(np.linalg.norm(steps[2, :3]), lo)
    np.testing.assert_array_equal(steps[:, 3:], motion[:, 3:])  # rotations are the pairs' own
    assert rule.bounded == [0, 2] and rule.no_scale == []
    np.testing.assert_allclose(fused_step_bounds(pairs, 3.0)[1], 2 * hi)  # twice the height, twice the step
    wide = _pairs([ok], cue=0.01, sigma=5.0)  # an uncertain cue: at most a factor e either way
    np.testing.assert_allclose(fused_step_bounds(wide, 1.0), ([0.01 / np.e], [0.01 * np.e]))


def test_an_ok_pair_without_a_road_cue_steps_the_last_bounded_length_decaying():
    ok = PairStatus.OK
    pairs = _pairs([ok, ok, ok, ok, PairStatus.DEGENERATE, ok], dt=0.25)
    cue = PAIR_FEATURES.index("road_step_fused")
    pairs[[0, 2, 3, 4], cue] = 0.0  # no road seen at the start, and lost after pair 1
    motion = np.tile([0.0, 0.0, 0.5, 0.0, 0.01, 0.0], (6, 1))
    motion[2, :3] = [0.3, 0.0, 0.4]  # the network's free step there: only its direction is kept
    rule = StepRule()
    steps = rule.steps(motion, pairs, heights=1.0)
    assert steps[0, :3].tolist() == [0.0, 0.0, 0.0]  # before any cue: no length to carry
    np.testing.assert_array_equal(steps[1], motion[1])
    np.testing.assert_allclose(steps[2, :3], [0.3, 0.0, 0.4] * np.array(0.5 * 0.5**0.25 / 0.5))
    np.testing.assert_allclose(np.linalg.norm(steps[3, :3]), 0.5 * 0.5**0.5)
    np.testing.assert_allclose(steps[4, :3], motion[1, :3] * 0.5**0.75)  # a failed pair decays on
    np.testing.assert_array_equal(steps[5], motion[5])
    np.testing.assert_array_equal(steps[:4, 3:], motion[:4, 3:])
    assert rule.no_scale == [0, 2, 3] and rule.bounded == []


@pytest.mark.parametrize("name", ["all", "open_road", "park", "night"])
def test_the_bound_is_the_one_the_shipped_models_put_on_their_learned_ratio(name):
    import torch

    from pairvo.models.feature_spec import default_net_config
    from pairvo.models.net_config import MotionNetConfig
    from pairvo.models.pretrained import shipped_dir

    assert FUSED_BOUND_SIGMAS == default_net_config()["ground_ratio_sigmas"]
    default = {f.name: f.default for f in dataclasses.fields(MotionNetConfig)}
    assert FUSED_BOUND_LOG_MAX == default["ground_log_ratio_max"]
    config = torch.load(shipped_dir(name) / "model.pt", map_location="cpu", weights_only=False)["config"]
    assert (config["ground_ratio_sigmas"], config["ground_log_ratio_max"]) == (FUSED_BOUND_SIGMAS, FUSED_BOUND_LOG_MAX)


def test_the_run_summary_says_which_steps_had_no_metric_scale_and_which_the_cue_bounded():
    from pairvo.models.session import SessionResult
    from pairvo.pipelines.infer import scale_lines

    motions = np.array([[0.0, 0.0, 0.2, 0, 0, 0], [0.0, 0.0, 0.1, 0, 0, 0], [0.0, 0.0, 1.0, 0, 0, 0]])
    poses = np.repeat(np.eye(4)[None], 4, 0)
    res = SessionResult(poses, np.arange(4.0), motions, {}, [], 1.65, ("ok",) * 3, no_scale=(0, 1), bounded=(2,))
    assert res.no_scale_motion()[:2] == (2, pytest.approx(0.3))
    no_scale, bounded = scale_lines(res)
    assert no_scale.startswith("2 pair(s) without a metric scale") and "moved 0.300 m" in no_scale
    assert "--camera-height" in no_scale and bounded.startswith("1 pair(s) whose learned step strayed")
    assert scale_lines(SessionResult(poses, np.arange(4.0), motions, {}, [])) == []
