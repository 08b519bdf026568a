from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pairvo.features.schema import PairStatus
from pairvo.models.feature_spec import PAIR_FEATURES
from pairvo.pipelines.baselines import BaselineSequence, GeometricVO, build_baseline, load_baseline
from pairvo.pipelines.baselines.common import geometry_prior, gt_speeds


def _flag(seq: BaselineSequence, k: int, status: PairStatus) -> BaselineSequence:
    """A copy of ``seq`` whose pair ``k`` is flagged the way the Parquet loader writes it."""
    pairs = seq.tensors.pairs.copy()
    for s in PairStatus:
        pairs[k, PAIR_FEATURES.index(f"status_{s.value}")] = float(s is status)
    pairs[k, 3:6] = 0.0
    pairs[k, PAIR_FEATURES.index("dir_valid")] = 0.0
    return BaselineSequence(dataclasses.replace(seq.tensors, pairs=pairs), seq.source, seq.intrinsics)


def test_oracle_reproduces_step_lengths_and_rotation(tiny_splits):
    model = build_baseline("geometric_oracle").fit(tiny_splits["train"], tiny_splits["val"])
    assert model.oracle and model.name == "geometric_oracle"
    for seq in tiny_splits["test"] + tiny_splits["val"]:
        pred = model.predict(seq)
        gt = seq.tensors.target.astype(np.float64)
        assert pred.shape == (len(seq), 6)
        np.testing.assert_allclose(np.linalg.norm(pred[:, :3], axis=1), np.linalg.norm(gt[:, :3], axis=1), rtol=1e-12)
        _, _, ok = geometry_prior(seq.tensors)
        assert ok.sum() >= len(seq) // 2
        np.testing.assert_array_equal(pred[ok, 3:], seq.tensors.pairs[ok, :3].astype(np.float64))
        # the stored direction is the essential matrix's, close to (not equal to) the truth's
        cos = (
            np.sum(pred[:, :3] * gt[:, :3], 1) / np.linalg.norm(pred[:, :3], axis=1) / np.linalg.norm(gt[:, :3], axis=1)
        )
        assert np.median(cos[ok]) > 0.9


def test_mean_speed_scale_and_round_trip(tiny_splits, tmp_path):
    model = GeometricVO().fit(tiny_splits["train"], tiny_splits["val"])
    assert not model.oracle and model.name == "geometric"
    assert model.mean_speed == pytest.approx(float(np.mean(gt_speeds(tiny_splits["train"][0].tensors))), rel=1e-12)
    seq = tiny_splits["test"][0]
    pred = model.predict(seq)
    np.testing.assert_allclose(np.linalg.norm(pred[:, :3], axis=1), model.mean_speed * 0.1, rtol=1e-6)
    again = load_baseline(model.save(tmp_path / "geo"))
    assert isinstance(again, GeometricVO) and again.name == "geometric"
    np.testing.assert_array_equal(again.predict(seq), pred)


def test_flagged_pairs_carry_the_previous_motion(tiny_splits):
    model = build_baseline("geometric_oracle").fit(tiny_splits["train"], tiny_splits["val"])
    seq = tiny_splits["test"][0]
    _, _, ok = geometry_prior(seq.tensors)
    j = int(np.nonzero(ok[:-2])[0][0])  # an ok pair followed by two we flag
    base = model.predict(seq)
    flagged = model.predict(_flag(_flag(seq, j + 1, PairStatus.PURE_ROTATION), j + 2, PairStatus.TOO_FEW_INLIERS))
    step = np.linalg.norm(base[:, :3], axis=1)
    for k in (j + 1, j + 2):
        np.testing.assert_array_equal(flagged[k, 3:], base[j, 3:])
        np.testing.assert_allclose(flagged[k, :3], base[j, :3] / step[j] * step[k], rtol=1e-12)
    np.testing.assert_array_equal(np.delete(flagged, [j + 1, j + 2], 0)[: j + 1], base[: j + 1])
    first = model.predict(_flag(seq, 0, PairStatus.DEGENERATE))[0]  # nothing to carry: still, straight ahead
    np.testing.assert_allclose(first, [0, 0, step[0], 0, 0, 0], atol=1e-15)
