"""Two-view model selection (issue 23): E against the rotation-only model by GRIC, the motion prior
(model hysteresis, E's decomposition nearest the previous direction), causal in chunks as in a
stream, the schema bump, and the step of a pair whose translation is unobservable.

The pairs are synthetic: random 3-D points at 1–5 m seen by a 640x480 camera (f = 525 px, a TUM
RGB-D-like handheld camera) with 0.5 px noise and 10 % mismatches.
"""

from __future__ import annotations

import numpy as np
import pytest
from feature_fixtures import make_sequence

from pairvo.core.geometry import rotation_angle, rotvec_to_matrix
from pairvo.features.psc_ransac import MotionPrior, PscConfig, _prior_guided_essential, psc_ransac, select_model
from pairvo.features.schema import PAIRS, SCHEMA_VERSION, ModelReason, PairStatus, TwoViewModel
from pairvo.features.two_view import (
    _choose_decomposition,
    _decompositions,
    essential_pose,
    essential_ransac,
    triangulate_depths,
)

K = np.array([[525.0, 0.0, 319.5], [0.0, 525.0, 239.5], [0.0, 0.0, 1.0]])
W, H = 640, 480


def _pair(seed: int, rotvec, t, n: int = 600, patch: bool = False):
    """Matches u0, u1 (n, 2) of points at 1–5 m under X1 = R·X0 + t (m), 0.5 px noise, 10 %
    mismatches; ``patch``: only points seen in a 200x150 px patch (a poster on a bare wall). → u0, u1, R."""
    rng = np.random.default_rng(seed)
    R = rotvec_to_matrix(np.asarray(rotvec, np.float64))
    lo, hi = ([220, 165], [420, 315]) if patch else ([0, 0], [W, H])
    u0 = rng.uniform(lo, hi, (n * 3, 2))
    X0 = np.c_[u0, np.ones(len(u0))] @ np.linalg.inv(K).T * rng.uniform(1.0, 5.0, (len(u0), 1))
    p = (X0 @ R.T + np.asarray(t, np.float64)) @ K.T
    u1 = p[:, :2] / p[:, 2:]
    seen = (p[:, 2] > 0) & (u1 >= 0).all(1) & (u1 < [W, H]).all(1)
    u0, u1 = u0[seen][:n] + rng.normal(0, 0.5, (n, 2)), u1[seen][:n] + rng.normal(0, 0.5, (n, 2))
    k = n // 10
    u1[:k] = u0[:k] + rng.uniform(-30, 30, (k, 2))
    order = rng.permutation(n)
    return u0[order], u1[order], R


def _axis(seed: int) -> np.ndarray:
    a = np.random.default_rng(100 + seed).normal(size=3)
    return a / np.linalg.norm(a)


@pytest.mark.parametrize("patch", [False, True])
def test_pure_rotation_chooses_the_rotation_only_model(patch):
    """A camera turning 2° in place: pure_rotation with the rotation-only model's rotation (the
    landed code took E here: status ok with an invented direction, or degenerate)."""
    errors = []
    for seed in range(6):
        u0, u1, R = _pair(seed, np.radians(2.0) * _axis(seed), [0, 0, 0], patch=patch)
        r = psc_ransac(u0, u1, K, PscConfig(), seed)
        assert r.status is PairStatus.PURE_ROTATION
        assert r.model is TwoViewModel.ROTATION and r.model_reason is ModelReason.SCORE and r.model_score > 0.2
        assert r.fit is None and r.rotation is not None  # no translation direction
        assert r.psc_inlier.sum() > 0.8 * len(u0) and not r.psc_inlier[: len(u0) // 10].all()
        errors.append(np.degrees(rotation_angle(r.rotation.T @ R)))
    assert np.median(errors) < 0.04 and max(errors) < 0.1


@pytest.mark.parametrize("t", [[0, 0, -0.05], [0.05, 0, 0]], ids=["forward", "sideways"])
def test_translation_with_parallax_chooses_the_essential_matrix(t):
    """5 cm forward or sideways at 1–5 m: the translation is observed, E wins by a wide margin."""
    for seed in range(4):
        u0, u1, R = _pair(seed, np.radians(0.5) * _axis(seed), t)
        r = psc_ransac(u0, u1, K, PscConfig(), seed)
        assert r.status is PairStatus.OK and r.model is TwoViewModel.ESSENTIAL
        assert r.model_score < -0.5
        assert np.degrees(np.arccos(np.clip(r.fit.t @ (np.asarray(t) / np.linalg.norm(t)), -1, 1))) < 5.0
        assert np.degrees(rotation_angle(r.fit.R.T @ R)) < 0.1


def _split_cheirality(n_front: int, n_behind: int):
    """Normalised matches of which ``n_front`` triangulate in front under (R, t) and ``n_behind``
    under (R, −t): the same essential matrix, two directions with close cheirality counts."""
    rng = np.random.default_rng(0)
    R, t = rotvec_to_matrix(np.array([0.0, 0.01, 0.0])), np.array([0.0, 0.0, -1.0])
    x0 = rng.uniform(-0.5, 0.5, (n_front + n_behind, 2))
    X0 = np.c_[x0, np.ones(len(x0))] * rng.uniform(5.0, 20.0, (len(x0), 1))
    sign = np.r_[np.ones(n_front), -np.ones(n_behind)][:, None]
    X1 = X0 @ R.T + sign * t
    return x0, X1[:, :2] / X1[:, 2:], R, t


def _pose_of(E, x0, x1, prior_t=None):
    """The decomposition of E the pipeline chooses for the matches x0, x1 (``essential_poses``'
    two steps)."""
    return _choose_decomposition(_decompositions(E, x0, x1), prior_t)


def test_the_prior_picks_the_previous_direction_among_close_decompositions():
    """A flip case: 60 matches put (R, t) in front, 55 put (R, −t). Without a prior the count wins
    (t); a prior of −t (the previous pairs drove that way) takes −t, within 20 % of the best count;
    against a clear count (60 to 30) the evidence wins."""
    x0, x1, R, t = _split_cheirality(60, 55)
    E = np.cross(np.eye(3), t) @ R  # [t]x R
    count, _, t_best, _, t_count, used = _pose_of(E, x0, x1)
    assert t_best @ t > 0.99 and not used and count == 60
    count, R_p, t_p, _, t_count, used = _pose_of(E, x0, x1, prior_t=-t)
    assert t_p @ t < -0.99 and used and count == 55 and t_count @ t > 0.99
    assert np.degrees(rotation_angle(R_p.T @ R)) < 1e-6
    z0, z1 = triangulate_depths(R_p, t_p, x0, x1)
    assert ((z0 > 0) & (z1 > 0)).sum() == 55
    x0, x1, R, t = _split_cheirality(60, 30)
    _, _, t_c, _, _, used = _pose_of(E, x0, x1, prior_t=-t)
    assert t_c @ t > 0.99 and not used


def test_the_previous_pairs_essential_matrix_guides_ransac_out_of_the_wrong_basin():
    """Slow forward driving with a little yaw has a second solution, sideways translation plus a
    compensating yaw (rendered night pair 75: 4.2° off). Given that wrong E as RANSAC's, the
    previous pair's E selects the inliers E is re-estimated on, and the re-estimate wins (more
    inliers, the true rotation); a wrong prior does not displace RANSAC's right E."""
    R_true, t_true = rotvec_to_matrix(np.array([0, np.radians(0.5), 0])), np.array([0, 0, -0.05])
    u0, u1, _ = _pair(3, [0, np.radians(0.5), 0], t_true)
    R_side, t_side = rotvec_to_matrix(np.array([0, np.radians(4.0), 0])), np.array([-1.0, 0, 0])
    wrong_E = np.cross(np.eye(3), t_side) @ R_side
    wrong = (wrong_E, np.ones(len(u0), bool))
    right_prior = MotionPrior(TwoViewModel.ESSENTIAL, t_true / 0.05, R_true)
    conf = PscConfig()
    (E, inliers), used = _prior_guided_essential(u0, u1, K, conf, 3, wrong, right_prior)
    assert used and inliers.sum() > 0.8 * len(u0)
    fit = essential_pose(E, inliers, u0, u1, K, prior_t=right_prior.t)
    assert np.degrees(rotation_angle(fit.R.T @ R_true)) < 0.1
    found = essential_ransac(u0, u1, K, 3)
    wrong_prior = MotionPrior(TwoViewModel.ESSENTIAL, t_side, R_side)
    (E, _), used = _prior_guided_essential(u0, u1, K, conf, 3, found, wrong_prior)
    assert not used and E is found[0]


def test_the_prior_keeps_the_previous_model_within_the_margin():
    """1 cm forward at 1–5 m is on the edge (GRIC score −0.14 here): after a rotation-only pair the
    rotation stays (reason ``prior``), after an E pair E stays; the pair's own evidence (the next
    pair's prior) does not depend on the prior it got."""
    u0, u1, _ = _pair(1, [0, np.radians(0.5), 0], [0, 0, -0.01], n=400)
    conf = PscConfig()
    alone = select_model(u0, u1, K, conf, 1)
    assert -conf.prior_margin < alone.score < 0 and alone.model is TwoViewModel.ESSENTIAL
    after_rot = select_model(u0, u1, K, conf, 1, MotionPrior(TwoViewModel.ROTATION))
    assert after_rot.model is TwoViewModel.ROTATION and after_rot.reason is ModelReason.PRIOR
    after_e = select_model(u0, u1, K, conf, 1, MotionPrior(TwoViewModel.ESSENTIAL, np.array([0, 0, -1.0])))
    assert after_e.model is TwoViewModel.ESSENTIAL and after_e.reason is ModelReason.SCORE
    for sel in (after_rot, after_e):
        assert sel.evidence.model is alone.evidence.model
        np.testing.assert_array_equal(sel.evidence.t, alone.evidence.t)
    # a clear score is not overruled: pure rotation after an E pair is still rotation
    u0, u1, _ = _pair(2, np.radians(2.0) * _axis(2), [0, 0, 0])
    assert select_model(u0, u1, K, conf, 2, after_e.evidence).model is TwoViewModel.ROTATION


def test_chunks_carry_the_prior_as_a_stream_does(tmp_path, tiny_preset):
    """Each 2-pair chunk starts with the prior of the pair before it (one extra pair), so the
    batch job's pairs equal the stream's, prior included."""
    from pairvo.features.pair import PairStream
    from pairvo.features.pair_tables import open_table
    from pairvo.features.preset import load_feature_preset
    from pairvo.pipelines.extraction.extract import extract_features
    from pairvo.pipelines.extraction.sources import Source
    from pairvo.pipelines.readers import open_sequence

    seq = make_sequence(tmp_path / "s", n=9)
    conf, chunk = load_feature_preset(tiny_preset)
    out = extract_features(conf, [Source(f"kitti:{seq}", "k")], tmp_path / "ds", chunk, progress=False)
    batch = open_table(out, "pairs").to_table().sort_by("pair").to_pylist()
    reader = open_sequence(f"kitti:{seq}")
    stream = PairStream(reader.intrinsics.K, conf)
    rows = [r.row for i in range(len(reader)) if (r := stream.push(reader.read_image(i), i, i / 10)) is not None]
    keys = ("status", "model", "model_reason", "prior_model", "dir_prior", "n_psc_inliers", "e_rx", "e_ty")
    assert rows[0]["prior_model"] is None and all(r["prior_model"] is not None for r in rows[1:])
    assert [{k: b[k] for k in keys} for b in batch] == [
        {k: (np.float32(r[k]).item() if k in ("e_rx", "e_ty") else r[k]) for k in keys} for r in rows
    ]


def test_schema_4_has_the_model_selection_columns():
    assert SCHEMA_VERSION == 5
    assert {"model", "model_reason", "model_score", "dir_prior", "prior_model"} <= set(PAIRS.names)
    assert {m.value for m in TwoViewModel} == {"essential", "rotation"}


def test_a_pure_rotation_step_turns_by_the_pairs_rotation_and_does_not_move():
    """Translation unobservable: the step is the pair's own rotation (its e_r inputs) and zero
    translation, whatever the model says; other pairs keep the model's motion."""
    from pairvo.models.feature_spec import PAIR_FEATURES
    from pairvo.models.motion_rules import rotation_only, trajectory_steps

    pairs = np.zeros((3, len(PAIR_FEATURES)), np.float32)
    pairs[:, PAIR_FEATURES.index("rot_valid")] = 1.0
    pairs[:, :3] = [[0.01, 0.02, 0.03], [0.0, 0.035, 0.0], [0.0, 0.0, 0.0]]
    pairs[0, PAIR_FEATURES.index("status_ok")] = 1.0
    pairs[1, PAIR_FEATURES.index("status_pure_rotation")] = 1.0
    pairs[2, PAIR_FEATURES.index("status_no_motion")] = 1.0
    pairs[0, PAIR_FEATURES.index("road_step_fused")] = 1.0  # a road cue the ok pair's step lies within
    pairs[0, PAIR_FEATURES.index("road_step_fused_sigma")] = 0.5
    assert rotation_only(pairs).tolist() == [False, True, False]
    motion = np.full((3, 6), 0.5)
    steps = trajectory_steps(motion, pairs, heights=1.0)
    assert steps[0].tolist() == [0.5] * 6 and steps[2].tolist() == [0.0] * 6
    np.testing.assert_allclose(steps[1], [0, 0, 0, 0.0, 0.035, 0.0], atol=1e-7)
    np.testing.assert_allclose(trajectory_steps(motion[1], pairs[1], heights=1.0), steps[1])


def test_the_run_summary_says_how_far_the_pose_moved_over_unobservable_pairs():
    from pairvo.models.session import SessionResult
    from pairvo.pipelines.infer import unobservable_lines

    motions = np.array([[1.0, 0, 0, 0, 0, 0], [0, 0, 0, 0, np.radians(2.0), 0], [0, 0, 0, 0, np.radians(1.0), 0]])
    res = SessionResult(np.repeat(np.eye(4)[None], 4, 0), np.arange(4.0), motions, {}, [], 1.65,
                        ("ok", "pure_rotation", "pure_rotation"))  # fmt: skip
    n, metres, degrees = res.unobservable_motion()
    assert (n, metres) == (2, 0.0) and abs(degrees - 3.0) < 1e-9
    (line,) = unobservable_lines(res)
    assert "2 pair(s)" in line and "moved 0.000 m" in line and "turned 3.00°" in line and "rotation alone" in line
    assert unobservable_lines(SessionResult(res.poses, res.timestamps, motions, {}, [])) == []


def test_a_camera_matrix_cut_from_a_projection_matrix_finds_the_same_essential_matrix():
    """K as P[:, :3] of a KITTI projection matrix is a non-contiguous view, which OpenCV 5's MAGSAC
    (pairvo's default) read wrongly and found no E at all with; RANSAC read it right."""
    u0, u1, _ = _pair(5, [0, np.radians(0.5), 0], [0.0, 0.0, -0.5])
    P = np.c_[K, np.zeros(3)]
    assert not P[:, :3].flags["C_CONTIGUOUS"]
    found, cut = essential_ransac(u0, u1, K, 0), essential_ransac(u0, u1, P[:, :3], 0)
    assert found is not None and cut is not None
    assert np.allclose(cut[0], found[0]) and np.array_equal(cut[1], found[1])
