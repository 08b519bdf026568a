from __future__ import annotations

import csv

import numpy as np
import pytest

from pairvo.pipelines.baselines import DeepVO, load_baseline

# small enough for a few seconds on 2 cores, big enough for several steps per epoch
CONF = {
    "epochs": 4,
    "window": 4,
    "stride": 2,
    "batch_size": 2,
    "lr": 0.002,
    "channels": [4, 8, 8, 8, 16, 16, 16, 16, 32],
    "lstm_hidden": 16,
    "conv_dropout": 0.0,
    "lstm_dropout": 0.0,
}


@pytest.fixture(scope="module")
def trained(tiny_splits, tmp_path_factory):
    out = tmp_path_factory.mktemp("deepvo")
    return DeepVO(CONF).fit(tiny_splits["train"], tiny_splits["val"], out_dir=out), out


def test_training_lowers_the_loss(trained):
    model, out = trained
    losses = [r["train_loss"] for r in model.history]
    assert len(losses) == CONF["epochs"] and np.isfinite(losses).all()
    assert losses[-1] < losses[0]
    with open(out / "loss.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == CONF["epochs"] and float(rows[-1]["train_loss"]) == pytest.approx(losses[-1])
    assert 1 <= model.fit_summary["best_epoch"] <= CONF["epochs"]


def test_stateful_prediction_equals_windowed(trained, tiny_splits):
    model, _ = trained
    seq = tiny_splits["test"][0]
    whole = model.predict(seq, chunk=len(seq))
    assert whole.shape == (len(seq), 6) and np.isfinite(whole).all()
    for chunk in (1, 5):
        np.testing.assert_allclose(model.predict(seq, chunk=chunk), whole, atol=1e-6)


def test_save_load_round_trip_and_determinism(trained, tiny_splits, tmp_path):
    model, _ = trained
    seq = tiny_splits["test"][0]
    again = load_baseline(model.save(tmp_path / "deepvo"))
    assert isinstance(again, DeepVO) and again.history == model.history
    np.testing.assert_array_equal(again.predict(seq), model.predict(seq))
    other = DeepVO(CONF).fit(tiny_splits["train"], tiny_splits["val"])  # same seed, same config
    np.testing.assert_array_equal(other.predict(seq), model.predict(seq))
