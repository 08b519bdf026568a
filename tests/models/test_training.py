"""MotionNet and its training on small synthetic sentences (no features or renderer needed)."""

import json

import numpy as np
import pytest
import torch

from pairvo.models.net import MotionNet, MotionNetConfig, count_parameters
from pairvo.models.train import fit, load_model, predict_sequence
from pairvo.models.train_config import TrainConfig
from pairvo.models.windows import SequenceTensors, WindowDataset

N_TOK, FT, FP = 24, 6, 10


def make_sequence(name, pairs=48, seed=0, zero_match_every=0):
    """Tokens are flows whose mean encodes the forward step; pair columns carry a noisy rotation."""
    rng = np.random.default_rng(seed)
    speed = 1.0 + 0.5 * np.sin(np.arange(pairs) / 5.0 + seed)
    yaw = 0.02 * np.cos(np.arange(pairs) / 7.0 + seed)
    target = np.zeros((pairs, 6), np.float32)
    target[:, 2], target[:, 4] = speed, yaw
    tokens = rng.normal(0, 0.1, (pairs, N_TOK, FT)).astype(np.float32)
    tokens[..., 0] += speed[:, None]
    mask = np.ones((pairs, N_TOK), bool)
    mask[:, N_TOK // 2 :] = rng.random((pairs, N_TOK - N_TOK // 2)) < 0.5
    if zero_match_every:
        mask[::zero_match_every] = False
        tokens[::zero_match_every] = 0
    cols = rng.normal(0, 1, (pairs, FP)).astype(np.float32)
    cols[:, :6] = 0
    cols[:, 4] = yaw + rng.normal(0, 1e-3, pairs)  # essential-matrix rotation (prior)
    cols[:, 5] = 1.0  # translation direction +z
    if zero_match_every:
        cols[::zero_match_every, :6] = 0  # a flagged pair: no geometry
    return SequenceTensors(name, tokens, mask, cols, target)


CONF_NET = {"prior_rot_idx": (3, 4, 3), "prior_dir_idx": (0, 1, 5), "rot_valid_idx": -1, "dir_valid_idx": -1}


def test_parameter_budget():
    net = MotionNet(MotionNetConfig(token_dim=14, pair_dim=24))
    assert count_parameters(net) <= 300_000


def test_learns_a_synthetic_mapping(tmp_path):
    train = [make_sequence(f"t{i}", seed=i) for i in range(6)]
    val = [make_sequence("v", seed=99)]
    conf = TrainConfig(max_epochs=25, patience=0, window=8, stride=4, batch_size=8, net=CONF_NET)
    res = fit(train, val, conf, tmp_path / "run", progress=False)
    rows = [line.split(",") for line in (tmp_path / "run/metrics.csv").read_text().splitlines()]
    header, body = rows[0], rows[1:]
    col = header.index("train_loss")
    losses = [float(r[col]) for r in body if r[col]]
    assert losses[-1] < losses[0] / 10, losses
    for name in ["model.pt", "best.ckpt", "config.yaml", "metrics.csv", "loss_curve.png", "summary.json"]:
        assert (tmp_path / "run" / name).is_file(), name
    summary = json.loads((tmp_path / "run/summary.json").read_text())
    assert summary["stop"]["rule"] == "max_epochs" and summary["parameters"] == res.summary["parameters"]


@pytest.mark.parametrize("rule", ["threshold", "patience", "max_epochs"])
def test_each_stop_rule_stops_and_says_so(tmp_path, rule):
    train, val = [make_sequence("t", seed=1)], [make_sequence("v", seed=2)]
    conf = TrainConfig(max_epochs=4, window=8, batch_size=8, net=CONF_NET, patience=0, threshold=0.0)
    if rule == "threshold":
        conf.threshold, conf.max_epochs = 1e9, 50
    elif rule == "patience":
        conf.patience, conf.max_epochs, conf.lr = 1, 50, 0.0  # lr 0: no improvement, ever
    res = fit(train, val, conf, tmp_path / rule, progress=False)
    assert res.summary["stop"]["rule"] == rule
    if rule == "threshold":
        assert res.summary["epochs_run"] == 1  # stopped after the first validation


def test_checkpoint_reloads_to_identical_outputs(tmp_path):
    seq = make_sequence("t", seed=3)
    res = fit(
        [seq],
        [make_sequence("v", seed=4)],
        TrainConfig(max_epochs=2, patience=0, net=CONF_NET),
        tmp_path / "r",
        progress=False,
    )
    net, meta = load_model(res.run_dir)
    again, _ = load_model(res.model_path)
    a, b = predict_sequence(net, seq), predict_sequence(again, seq)
    np.testing.assert_array_equal(a, b)
    from pairvo.models.lit import LitMotionModel

    lit = LitMotionModel.load_from_checkpoint(res.run_dir / "best.ckpt", map_location="cpu")
    np.testing.assert_array_equal(predict_sequence(lit.net, seq), a)
    assert meta["train_config"]["lr"] == 0.003


def test_window_and_stateful_run_agree():
    torch.manual_seed(0)
    seq = make_sequence("s", pairs=30, seed=5)
    net = MotionNet(MotionNetConfig(token_dim=FT, pair_dim=FP, **CONF_NET)).eval()
    whole = predict_sequence(net, seq, chunk=1000)
    np.testing.assert_allclose(predict_sequence(net, seq, chunk=7), whole, atol=1e-5)
    state, steps = None, []
    for t in range(len(seq)):
        m, state = net.step(
            torch.from_numpy(seq.tokens[t]), torch.from_numpy(seq.mask[t]), torch.from_numpy(seq.pairs[t]), state
        )
        steps.append(m.numpy())
    np.testing.assert_allclose(np.array(steps), whole, atol=1e-5)
    # a training window from the start of the sequence sees the same first pairs
    item = WindowDataset([seq], length=10)[0]
    with torch.no_grad():
        win, _ = net(item["tokens"][None], item["mask"][None], item["pairs"][None])
    np.testing.assert_allclose(win[0].numpy(), whole[:10], atol=1e-5)


def test_zero_match_pairs_are_valid_input(tmp_path):
    seq = make_sequence("z", seed=6, zero_match_every=3)
    assert not seq.mask[0].any()
    net = MotionNet(MotionNetConfig(token_dim=FT, pair_dim=FP, **CONF_NET))
    out = predict_sequence(net, seq)
    assert np.isfinite(out).all()
    fit(
        [seq],
        [make_sequence("v", seed=7, zero_match_every=2)],
        TrainConfig(max_epochs=1, patience=0, net=CONF_NET),
        tmp_path / "z",
        progress=False,
    )


def test_bad_training_input_is_refused_before_training(tmp_path):
    good = make_sequence("g")
    bad = make_sequence("b")
    bad.target[5, 2] = np.nan
    with pytest.raises(ValueError, match="sequence b: ground-truth motion of pair 5 is NaN"):
        fit([good, bad], [good], TrainConfig(), tmp_path)
    with pytest.raises(ValueError, match="validation split has no sequences"):
        fit([good], [], TrainConfig(), tmp_path)
    with pytest.raises(ValueError, match="training split has no sequences"):
        fit([], [good], TrainConfig(), tmp_path)
    assert not any(tmp_path.iterdir())


def test_training_is_deterministic(tmp_path):
    train, val = [make_sequence("t", seed=8)], [make_sequence("v", seed=9)]
    conf = TrainConfig(max_epochs=2, patience=0, net=CONF_NET)
    a = fit(train, val, conf, tmp_path / "a", progress=False)
    b = fit(train, val, conf, tmp_path / "b", progress=False)
    na, _ = load_model(a.run_dir)
    nb, _ = load_model(b.run_dir)
    for (k, va), vb in zip(na.state_dict().items(), nb.state_dict().values()):
        assert torch.equal(va, vb), k


def test_the_untrained_model_competes_on_validation(tmp_path):
    """With no learning (lr → 0) no epoch beats the start: the untrained model — for MotionNet with
    the road prior, the ground_plane rule — is the one kept; with learning, a better epoch wins."""
    train, val = [make_sequence("a", seed=1)], [make_sequence("v", seed=2)]
    frozen = fit(
        train, val, TrainConfig(max_epochs=2, patience=0, lr=1e-12, net=CONF_NET), tmp_path / "f", progress=False
    ).summary
    assert frozen["kept_initial_model"] and frozen["best_val_loss"] == frozen["initial_val_loss"]
    from pairvo.models.lit import LitMotionModel

    net, _ = load_model(tmp_path / "f")
    lit = LitMotionModel.load_from_checkpoint(tmp_path / "f" / "best.ckpt", map_location="cpu")
    np.testing.assert_array_equal(predict_sequence(lit.net, val[0]), predict_sequence(net, val[0]))
    learnt = fit(
        train, val, TrainConfig(max_epochs=30, patience=0, net=CONF_NET), tmp_path / "l", progress=False
    ).summary
    assert not learnt["kept_initial_model"] and learnt["best_val_loss"] < learnt["initial_val_loss"]


def _cue_sequence(name, bias, pairs=48, seed=0):
    """make_sequence with a road-plane cue (pair column 6, support in column 7) that is ``bias``
    off the true step: the rule's step is cue, the model learns a ratio to it."""
    seq = make_sequence(name, pairs, seed)
    seq.pairs[:, 6] = seq.target[:, 2] * (1.0 + bias)
    seq.pairs[:, 7] = np.log1p(1000.0)
    seq.pairs[:, 8:10] = 1.0  # valid rotation and direction: the step is the rule's times the ratio
    return seq


@pytest.mark.parametrize("bias, weight, learns", [(-0.02, 0.0, True), (-0.02, 0.06, False), (-0.15, 0.06, True)])
def test_small_cue_biases_are_not_learned_with_the_rule_deviation_penalty(tmp_path, bias, weight, learns):
    """A cue 2 % short is corrected without the L1 penalty and left alone with it (weight 0.06:
    corrections under ~3 % cost more than they gain); a 15 % one is corrected either way."""
    net_conf = {**CONF_NET, "ground_step_idx": 6, "ground_count_idx": 7, "rot_valid_idx": 8, "dir_valid_idx": 9}
    train = [_cue_sequence("a", bias, seed=1), _cue_sequence("b", bias, seed=3)]
    val = [_cue_sequence("v", bias, seed=2)]
    conf = TrainConfig(max_epochs=25, patience=0, log_step_weight=1.0, rule_deviation_weight=weight, net=net_conf)
    fit(train, val, conf, tmp_path, progress=False)
    net, _ = load_model(tmp_path)
    pred = predict_sequence(net, val[0])
    ratio = float(np.median(pred[:, 2] / val[0].pairs[:, 6]))  # the learned ratio to the rule
    correction = float(np.log(ratio))
    if learns:
        assert correction > 0.5 * -np.log1p(bias)
    else:
        assert abs(correction) < 0.005


@pytest.mark.parametrize("sigma, bound", [(0.01, 0.03), (0.2, None)])
def test_the_learned_ratio_stays_within_the_cues_sigmas(tmp_path, sigma, bound):
    """With ground_ratio_sigmas 3, a cue that says it is good to 1 % (fused sigma, pair column 10)
    is moved by at most 3 % however far off it is (15 % here); one that says 20 % is corrected."""
    net_conf = {
        **CONF_NET,
        **{"ground_step_idx": 6, "ground_count_idx": 7, "rot_valid_idx": 8, "dir_valid_idx": 9},
        **{"ground_sigma_idx": 10, "ground_ratio_sigmas": 3.0},
    }
    seqs = [_cue_sequence(name, -0.15, seed=seed) for name, seed in (("a", 1), ("b", 3), ("v", 2))]
    for seq in seqs:  # an 11th pair column: the cue's sigma
        seq.pairs = np.concatenate([seq.pairs, np.full((len(seq.pairs), 1), sigma, np.float32)], 1)
    conf = TrainConfig(max_epochs=25, patience=0, log_step_weight=1.0, net=net_conf)
    fit(seqs[:2], seqs[2:], conf, tmp_path, progress=False)
    net, _ = load_model(tmp_path)
    correction = np.log(predict_sequence(net, seqs[2])[:, 2] / seqs[2].pairs[:, 6])
    if bound is None:
        assert np.median(correction) > 0.5 * -np.log1p(-0.15)
    else:
        assert np.abs(correction).max() <= bound + 1e-6
        assert np.median(correction) > 0.5 * bound  # it moves as far as it may


def test_threshold_on_the_initial_scale_fires_on_the_ratio(tmp_path):
    """threshold_scale: initial compares val_loss / the untrained model's val loss, a ratio every run
    can reach; the stop record gives the ratio it fired at."""
    train, val = [make_sequence("t", seed=1)], [make_sequence("v", seed=2)]
    conf = TrainConfig(max_epochs=30, window=8, batch_size=8, net=CONF_NET, patience=0)
    conf.threshold, conf.threshold_scale = 0.999, "initial"
    res = fit(train, val, conf, tmp_path / "rel", progress=False)
    stop = res.summary["stop"]
    assert stop["rule"] == "threshold" and stop["threshold_scale"] == "initial"
    assert stop["scaled_value"] == pytest.approx(stop["value"] / res.summary["initial_val_loss"])
    assert stop["scaled_value"] < 0.999
    conf.threshold_scale = "first_epoch"
    res = fit(train, val, conf, tmp_path / "first", progress=False)
    stop = res.summary["stop"]
    assert stop["rule"] == "threshold" and stop["epoch"] >= 1  # epoch 0 is the reference
    assert stop["scaled_value"] == pytest.approx(stop["value"] / stop["reference"])
    with pytest.raises(ValueError, match="threshold_scale"):
        TrainConfig(threshold_scale="percent")
