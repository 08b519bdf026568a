"""``ground_plane``: E rotation and direction, step = camera height × running median of the road step.

The sequences here are hand-made pair columns (the stored E motion, the road-plane cue, the camera
heights), so every expected step is known exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from pairvo.core.errors import ConfigError
from pairvo.core.geometry import compose_relative, path_lengths
from pairvo.models.feature_spec import PAIR_FEATURES
from pairvo.models.windows import SequenceTensors
from pairvo.pipelines.baselines import (
    BaselineSequence,
    GeometricVO,
    ScaleSource,
    build_baseline,
    load_baseline,
    load_baseline_sequences,
    load_baselines_config,
)
from pairvo.pipelines.baselines.common import pair_column
from pairvo.pipelines.baselines.geometric import road_plane_steps

H = 1.65
DT = 0.1


def _sequence(steps, height=H, inv_d=None, n_inliers=None, name="synthetic/seq_000") -> BaselineSequence:
    """A turning sequence with exact E motion; ``inv_d`` defaults to the exact cue steps / height."""
    steps = np.asarray(steps, np.float64)
    P = len(steps)
    k = np.arange(P)
    rot = np.stack([0.002 * np.sin(k), 0.01 + 0.005 * np.cos(0.3 * k), np.zeros(P)], 1)
    direction = np.stack([0.05 * np.sin(0.2 * k), 0.01 * np.ones(P), np.ones(P)], 1)
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    target = np.concatenate([direction * steps[:, None], rot], 1)
    pairs = np.zeros((P, len(PAIR_FEATURES)), np.float64)
    pairs[:, 0:3], pairs[:, 3:6] = rot, direction
    for col, v in (("rot_valid", 1.0), ("dir_valid", 1.0), ("status_ok", 1.0), ("dt", DT)):
        pairs[:, PAIR_FEATURES.index(col)] = v
    heights = np.broadcast_to(np.asarray(height, np.float64), (P,)).copy()
    inv_d = steps / heights if inv_d is None else np.asarray(inv_d, np.float64)
    n_inliers = np.full(P, 200) if n_inliers is None else np.asarray(n_inliers)
    has = np.isfinite(inv_d)  # as pairvo.models.sentences.pair_features writes them: 0 where there is no plane
    pairs[:, PAIR_FEATURES.index("road_step")] = np.where(has, inv_d, 0.0)
    pairs[:, PAIR_FEATURES.index("log_n_road")] = np.where(has, np.log1p(n_inliers), 0.0)
    tensors = SequenceTensors(
        name,
        np.zeros((P, 1, 1), np.float32),
        np.zeros((P, 1), bool),
        pairs.astype(np.float32),
        target.astype(np.float32),
        "synthetic",
        "test",
        np.arange(P + 1) * DT,
        heights=heights,
    )
    return BaselineSequence(tensors, "synthetic:/nowhere")


@pytest.fixture
def model():
    train = _sequence(np.full(30, 1.2))  # mean training speed 12 m/s
    return build_baseline("ground_plane").fit([train], [])


def _motion(seq) -> np.ndarray:
    """The sequence's E motion with a given step: what the baseline should compose."""
    return seq.tensors.pairs[:, :6].astype(np.float64)


def test_registered_and_round_trips(model, tmp_path):
    assert model.name == "ground_plane" and not model.oracle
    assert model.config.scale is ScaleSource.ROAD_PLANE and model.config.road_window == 5
    assert model.mean_speed == pytest.approx(12.0, rel=1e-6)
    assert load_baselines_config()["ground_plane"]["road_window"] == 5
    seq = _sequence(np.full(12, 0.9))
    again = load_baseline(model.save(tmp_path / "gp"))
    assert isinstance(again, GeometricVO) and again.name == "ground_plane"
    np.testing.assert_array_equal(again.predict(seq), model.predict(seq))
    with pytest.raises(Exception, match="scale belongs to the name"):
        build_baseline("geometric", {"scale": "road_plane"})


def test_exact_cue_gives_the_exact_trajectory(model):
    seq = _sequence(np.full(40, 0.85))  # constant speed: the median is the step itself
    pred = model.predict(seq)
    np.testing.assert_allclose(pred, seq.tensors.target.astype(np.float64), atol=1e-6)
    gt = compose_relative(seq.tensors.target.astype(np.float64))
    np.testing.assert_allclose(compose_relative(pred), gt, atol=1e-5)


def test_running_median_of_the_last_five_valid_values():
    inv_d = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, np.nan, 2.0, 9.0])
    valid = np.isfinite(inv_d)
    steps = road_plane_steps(inv_d, valid, np.full(len(inv_d), 2.0), np.full(len(inv_d), -1.0), 5)
    # windows: ..., [1,1,1,1,2] → 1, [1,1,1,2,2] → 1, [1,1,2,2,2] → 2, NaN keeps 2, [1,2,2,2,2] → 2, [2,2,2,2,9] → 2
    np.testing.assert_allclose(steps, 2.0 * np.array([1, 1, 1, 1, 1, 1, 1, 2, 2, 2, 2]))


def test_invalid_pairs_fall_back(model):
    steps = np.full(14, 0.8)
    inv_d = steps / H
    inv_d[[0, 1, 2]] = np.nan  # no plane yet: training mean speed × dt
    inv_d[7] = np.nan  # no plane: the previous step
    n_inl = np.full(14, 200)
    n_inl[10] = 3  # too few inliers: the previous step
    inv_d[10] = 5.0  # (and its wild value is never used)
    seq = _sequence(steps, inv_d=inv_d, n_inliers=n_inl)
    pred = model.predict(seq)
    got = np.linalg.norm(pred[:, :3], axis=1)
    expected = np.full(14, 0.8)
    expected[[0, 1, 2]] = model.mean_speed * DT
    np.testing.assert_allclose(got, expected, rtol=1e-6)
    np.testing.assert_allclose(pred[:, 3:], _motion(seq)[:, :3], atol=0)  # rotation: the stored E's
    np.testing.assert_allclose(pred[:, :3] / got[:, None], _motion(seq)[:, 3:], atol=1e-12)
    # a sequence without the cue at all: every step is the training mean speed × dt (like geometric)
    bare = _sequence(steps, inv_d=np.full(14, np.nan))
    np.testing.assert_allclose(np.linalg.norm(model.predict(bare)[:, :3], axis=1), model.mean_speed * DT, rtol=1e-6)


def test_min_inliers_is_configurable():
    train = _sequence(np.full(10, 1.0))
    lax = build_baseline("ground_plane", {"road_min_inliers": 0}).fit([train], [])
    strict = build_baseline("ground_plane", {"road_min_inliers": 500}).fit([train], [])
    seq = _sequence(np.full(8, 0.5))  # 200 inliers per pair
    np.testing.assert_allclose(np.linalg.norm(lax.predict(seq)[:, :3], axis=1), 0.5, rtol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(strict.predict(seq)[:, :3], axis=1), 1.0, rtol=1e-6)


def test_doubled_camera_height_doubles_the_path(model):
    steps = 0.6 + 0.2 * np.sin(np.arange(30) / 4.0)
    inv_d = steps / H
    base = model.predict(_sequence(steps, inv_d=inv_d))
    double = model.predict(_sequence(steps, inv_d=inv_d, height=2 * H))  # the per-pair column
    np.testing.assert_allclose(double[:, :3], 2 * base[:, :3], rtol=1e-12)
    np.testing.assert_array_equal(double[:, 3:], base[:, 3:])
    assert path_lengths(compose_relative(double))[-1] == pytest.approx(2 * path_lengths(compose_relative(base))[-1])


def test_the_report_lists_it():
    from pairvo.pipelines.report.config import known_methods, load_report_config
    from pairvo.pipelines.report.methods import DESCRIPTIONS

    conf = load_report_config("configs/report.yaml")
    assert conf.methods.index("ground_plane") == conf.methods.index("geometric") + 1
    assert conf.real.camera_height_m == 1.65
    assert "ground_plane" in known_methods() and "road-plane cue × camera height" in DESCRIPTIONS["ground_plane"]


def test_load_baseline_sequences_carries_the_cue_and_the_heights(tiny_features):
    seqs = load_baseline_sequences(tiny_features, ["park"], "test", camera_height_m=1.0)
    assert seqs
    for s in seqs:
        h = s.tensors.heights
        assert h.shape == (len(s),) and np.isfinite(h).all() and (h > 0).all()
        model = GeometricVO({"scale": "road_plane"})
        model.mean_speed = 1.0
        inv_d, valid, heights = model.road_cue(s)
        assert valid.mean() > 0.5 and np.array_equal(heights, h)
        assert np.isfinite(model.predict(s)).all()


def test_the_tracked_variant_steps_by_the_fused_cue_and_falls_back_before_it():
    from pairvo.pipelines.baselines.geometric import tracked_road_steps

    steps = tracked_road_steps(np.array([0.0, 0.5, 0.6]), np.full(3, 2.0), np.full(3, 7.0))
    assert steps.tolist() == [7.0, 1.0, 1.2]  # before the first road plane: the fallback (mean speed × dt)
    tracked = build_baseline("ground_plane_tracked")
    assert tracked.name == "ground_plane_tracked" and "carried through tracked points" in tracked.description
    with pytest.raises(ConfigError, match="scale belongs to the name"):
        build_baseline("geometric", {"scale": "road_tracked"})


def test_the_tracked_variant_reads_the_fused_column(tiny_features):
    seqs = load_baseline_sequences(tiny_features, ["park"], "test", camera_height_m=1.0)
    model = build_baseline("ground_plane_tracked")
    model.mean_speed = 1.0
    for s in seqs:
        fused = pair_column(s.tensors, "road_step_fused")
        assert (fused > 0).mean() > 0.5
        steps = model.step_lengths(s)
        ok = fused > 0
        assert np.allclose(steps[ok], s.tensors.heights[ok] * fused[ok])
