from __future__ import annotations

import numpy as np
import pytest
from sklearn.linear_model import LinearRegression

from pairvo.core.errors import ConfigError
from pairvo.pipelines.baselines import FlowSpeedRegression, load_baseline
from pairvo.pipelines.baselines.common import geometry_prior, gt_speeds, pair_dt, rolling_mean
from pairvo.pipelines.baselines.flow_speed import fit_no_intercept, road_mask


def test_single_parameter_fits_a_linear_relation_exactly():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.5, 3.0, 200)
    assert fit_no_intercept(x, 2.75 * x) == pytest.approx(2.75, rel=1e-12)
    x_nan = np.concatenate([x, [np.nan]])
    assert fit_no_intercept(x_nan, np.concatenate([2.75 * x, [1.0]])) == pytest.approx(2.75, rel=1e-12)
    y = 1.3 * x + 0.4 + rng.normal(0, 0.1, len(x))  # an intercept in the data is not fitted
    ref = LinearRegression(fit_intercept=False).fit(x[:, None], y).coef_[0]
    assert fit_no_intercept(x, y) == pytest.approx(ref, rel=1e-10)


def test_road_mask_and_smoother():
    m = road_mask((100, 200), [[0.4, 0.6], [0.6, 0.6], [0.9, 0.95], [0.1, 0.95]])
    assert m[90, 100] == 255 and m[20, 100] == 0 and m[90, 5] == 0
    np.testing.assert_allclose(rolling_mean(np.array([1.0, 2, 3, 4]), 2), [1, 1.5, 2.5, 3.5])
    with pytest.raises(ConfigError):
        FlowSpeedRegression({"road_polygon": [[0, 0], [2, 0]]})
    with pytest.raises(ConfigError, match="unknown option"):
        FlowSpeedRegression({"smoothing": 3})


def test_predicts_speed_on_the_tiny_set(tiny_splits, tmp_path):
    model = FlowSpeedRegression().fit(tiny_splits["train"], tiny_splits["val"])
    # ground-plane normalisation × each sequence's camera height makes the one parameter ≈ 1
    assert 0.7 < model.weight < 1.6  # above 1 where roadside points nearer than the road bias the feature
    seq = tiny_splits["test"][0]
    speed = model.predict_speed(seq)
    truth = gt_speeds(seq.tensors)
    assert np.isfinite(speed).all()
    mse = model.speed_mse(seq)
    assert mse < 0.1 * np.var(truth) + 0.05  # (m/s)²; the truth is ≈ 4.6 m/s
    assert mse < np.mean((model.mean_speed - truth) ** 2) + 0.05
    pred = model.predict(seq)
    np.testing.assert_allclose(np.linalg.norm(pred[:, :3], axis=1), speed * pair_dt(seq.tensors), rtol=1e-9)
    _, _, ok = geometry_prior(seq.tensors)
    np.testing.assert_array_equal(pred[ok, 3:], seq.tensors.pairs[ok, :3].astype(np.float64))
    assert model.fit_summary["val_speed_mse"] is not None
    again = load_baseline(model.save(tmp_path / "flow"))
    assert again.weight == model.weight
    np.testing.assert_array_equal(again.predict(seq), pred)
