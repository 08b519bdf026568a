"""Seed 001's CNN-VO and CNN-BiLSTM-VO (DeepVO's encoder with another temporal head) and the cost helpers."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from pairvo.core.errors import ConfigError
from pairvo.pipelines.baselines import (
    BaselineKind,
    DeepVO,
    TemporalHead,
    build_baseline,
    count_macs,
    count_trainable,
    load_baseline,
    motion_net_macs_per_pair,
)
from pairvo.pipelines.baselines.common import plain
from pairvo.pipelines.baselines.deepvo_data import sequence_frames, window_plan

# as tests/baselines/test_deepvo.py: a few seconds on 2 cores
CONF = {
    "epochs": 3,
    "window": 4,
    "stride": 2,
    "batch_size": 2,
    "lr": 0.002,
    "channels": [4, 8, 8, 8, 16, 16, 16, 16, 32],
    "lstm_hidden": 16,
    "fc_hidden": 16,
    "conv_dropout": 0.0,
    "lstm_dropout": 0.0,
}
COST_KEYS = {"parameters", "macs_per_pair", "passes_per_pair", "train_wall_time_s", "input", "uses_feature_stage"}


@pytest.fixture(scope="module")
def cnn_vo(tiny_splits):
    return build_baseline("cnn_vo", CONF).fit(tiny_splits["train"], tiny_splits["val"])


@pytest.fixture(scope="module")
def bilstm(tiny_splits):
    return build_baseline("cnn_bilstm_vo", CONF).fit(tiny_splits["train"], tiny_splits["val"])


def _pairs(model: DeepVO, seq) -> torch.Tensor:
    f = torch.from_numpy(sequence_frames(seq, model.config))
    return torch.stack([f[:-1], f[1:]], 1)  # (P, 2, H, W)


def test_names_heads_and_the_deepvo_form():
    assert build_baseline("cnn_vo").config.head is TemporalHead.NONE and build_baseline("cnn_vo").name == "cnn_vo"
    assert build_baseline("cnn_bilstm_vo").config.head is TemporalHead.BILSTM
    assert build_baseline("deepvo").name == "deepvo"
    with pytest.raises(ConfigError, match="head"):
        build_baseline("deepvo", {"head": "none"})
    # deepvo's saved / fingerprinted config is the one from before the head option
    assert not {"head", "fc_hidden"} & set(plain(build_baseline("deepvo").config))
    assert plain(build_baseline("cnn_vo").config)["head"] == "none"
    assert "fc_hidden" not in plain(build_baseline("cnn_bilstm_vo").config)
    assert "not streaming" in build_baseline("cnn_bilstm_vo").description


def test_cnn_vo_trains_and_is_stateless(cnn_vo, tiny_splits, tmp_path):
    model, seq = cnn_vo, tiny_splits["test"][0]
    losses = [r["train_loss"] for r in model.history]
    assert len(losses) == CONF["epochs"] and np.isfinite(losses).all() and losses[-1] < losses[0]
    whole = model.predict(seq, chunk=len(seq))
    assert whole.shape == (len(seq), 6) and np.isfinite(whole).all()
    np.testing.assert_allclose(model.predict(seq, chunk=1), whole, atol=1e-6)
    # a pair's motion does not depend on the other pairs: alone, or among the others reversed
    x = _pairs(model, seq)
    with torch.no_grad():
        alone = torch.cat([model.net(x[i : i + 1][None])[0][0] for i in range(len(x))]).double().numpy()
        rev = model.net(x.flip(0)[None])[0][0].flip(0).double().numpy()
    np.testing.assert_allclose(alone, whole, atol=1e-5)
    np.testing.assert_allclose(rev, whole, atol=1e-5)
    again = load_baseline(model.save(tmp_path / "cnn_vo"))
    assert isinstance(again, DeepVO) and again.name == "cnn_vo"
    np.testing.assert_array_equal(again.predict(seq), whole)


@pytest.mark.parametrize(
    "n_pairs,length,stride",
    [
        (1, 4, None),
        (3, 4, None),
        (4, 4, None),
        (11, 4, None),
        (11, 4, 1),
        (11, 4, 3),
        (12, 4, 4),
        (30, 8, None),
        (9, 5, None),
    ],
)
def test_window_plan_covers_every_pair_once(n_pairs, length, stride):
    starts, owner, L = window_plan(n_pairs, length, stride)
    assert L == min(length, n_pairs) and starts[0] == 0 and starts[-1] == n_pairs - L
    assert owner.shape == (n_pairs,) and set(owner) == set(range(len(starts)))  # each window used
    s = np.asarray(starts)[owner]
    i = np.arange(n_pairs)
    assert ((s <= i) & (i < s + L)).all()  # the owner contains the pair
    if stride is None and n_pairs >= 2 * L:  # inner pairs: a quarter window each side
        inner = (i >= L // 4) & (i < n_pairs - L // 4)
        assert (np.minimum(i - s, s + L - 1 - i)[inner] >= L // 4).all()
    with pytest.raises(ConfigError):
        window_plan(n_pairs, length, L + 1)


def test_bilstm_windowed_prediction(bilstm, tiny_splits, tmp_path):
    model, seq = bilstm, tiny_splits["test"][0]
    losses = [r["train_loss"] for r in model.history]
    assert len(losses) == CONF["epochs"] and np.isfinite(losses).all()
    out = model.predict(seq)
    assert out.shape == (len(seq), 6) and np.isfinite(out).all()
    # each pair is its owner window's output (the window run on its own)
    x = _pairs(model, seq)
    starts, owner, L = window_plan(len(seq), CONF["window"])
    assert len(starts) > 1
    with torch.no_grad():
        per_window = [model.net(x[s : s + L][None])[0][0].double().numpy() for s in starts]
    want = np.stack([per_window[owner[i]][i - starts[owner[i]]] for i in range(len(seq))])
    np.testing.assert_allclose(out, want, atol=1e-6)
    assert np.isfinite(model.predict(seq, stride=1)).all()
    again = load_baseline(model.save(tmp_path / "bilstm"))
    assert again.name == "cnn_bilstm_vo" and again.config.head is TemporalHead.BILSTM
    np.testing.assert_array_equal(again.predict(seq), out)


def test_cost_of_every_baseline(cnn_vo, bilstm):
    for kind in BaselineKind:
        c = build_baseline(kind).cost()
        assert set(c) == COST_KEYS, kind
    for model in (cnn_vo, bilstm):
        c = model.cost()
        assert c["parameters"] == count_trainable(model.net) > 0 and c["macs_per_pair"] > 0
        assert c["train_wall_time_s"] > 0
    assert bilstm.cost()["passes_per_pair"] == 2.0 and cnn_vo.cost()["passes_per_pair"] == 1.0
    assert build_baseline("geometric").cost()["macs_per_pair"] is None
    assert build_baseline("flow_speed").cost()["uses_feature_stage"] and not cnn_vo.cost()["uses_feature_stage"]


def test_count_macs_by_hand():
    net = nn.Sequential(nn.Conv2d(2, 4, 3, padding=1), nn.BatchNorm2d(4), nn.ReLU(), nn.Flatten(), nn.Linear(120, 7))
    net.train()
    # conv: 4·5·6 outputs × 2 in-channels × 3·3 = 2160; linear: 7 outputs × 120 = 840
    assert count_macs(net, (1, 2, 5, 6)) == 2160 + 840
    assert count_macs(net, torch.zeros(3, 2, 5, 6)) == 3 * 3000
    assert count_macs(net, (1, 2, 5, 6), per_layer=True) == {"0": 2160, "4": 840}
    assert net.training  # mode restored
    strided = nn.Conv2d(4, 8, 3, stride=2, padding=1, groups=2)  # 8·3·4 outputs × 2 × 9
    assert count_macs(strided, (1, 4, 5, 7)) == 8 * 3 * 4 * 2 * 9
    # LSTM per step: 4 gates × hidden × (inputs + hidden), per layer and direction
    lstm = nn.LSTM(10, 5, num_layers=2, batch_first=True)
    assert count_macs(lstm, (1, 3, 10)) == 3 * 4 * 5 * (10 + 5) + 3 * 4 * 5 * (5 + 5)
    bi = nn.LSTM(10, 5, num_layers=2, batch_first=True, bidirectional=True)
    assert count_macs(bi, (2, 3, 10)) == 2 * (2 * 3 * 4 * 5 * (10 + 5) + 2 * 3 * 4 * 5 * (10 + 5))


def test_macs_of_pairvos_motion_net():
    from pairvo.models.net import MotionNet, MotionNetConfig

    net = MotionNet(
        MotionNetConfig(
            token_dim=4, pair_dim=8, token_hidden=5, token_out=6, pair_hidden=7, lstm_hidden=8, lstm_layers=1
        )
    )
    # tokens: 10 × (4·5 + 5·6); pairs: 8·7; LSTM in 2·6 + 1 + 7 = 20: 4·8·(20 + 8); head: 8·64 + 64·7
    assert motion_net_macs_per_pair(net, 10) == 10 * (20 + 30) + 56 + 4 * 8 * 28 + 8 * 64 + 64 * 7


def test_deepvo_cost_counts_its_layers():
    model = DeepVO(CONF)
    c = model.cost()
    lstm_part = 4 * 16 * (model.net.rnn.input_size + 16) + 4 * 16 * (16 + 16)
    assert c["macs_per_pair"] == count_macs(model.net.cnn, (1, 2, 48, 160)) + lstm_part + 16 * 6
    assert c["parameters"] == sum(p.numel() for p in model.net.parameters())
    assert c["train_wall_time_s"] is None  # not fitted
