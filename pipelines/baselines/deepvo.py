"""DeepVO-style CNN-LSTM (seed 002, after Wang et al.): end-to-end monocular VO from raw frames,
and its two siblings of seed 001's comparison, the same encoder, input and training with another
temporal head (``DeepVOConfig.head``, :class:`TemporalHead`):

* ``lstm`` → ``deepvo`` (CNN-LSTM-VO): the stateful LSTM described below;
* ``none`` → ``cnn_vo`` (CNN-VO): no recurrence, each pair on its own: conv features →
  ``Linear(fc_hidden)`` → LeakyReLU → ``Linear(6)``; stateless, so a pair's motion does not depend
  on any other pair;
* ``bilstm`` → ``cnn_bilstm_vo`` (CNN-BiLSTM-VO): a bidirectional LSTM (``lstm_hidden`` per
  direction) over the window. It needs the future, so it is windowed, not streaming: at test time
  it runs over windows of ``window`` pairs at a stride of half a window (``window // 2``, at
  least 1; the last window ends at the last pair), and each pair's motion is taken from the one
  window whose centre is nearest to it (ties: the earlier window), so every pair is predicted
  once, with at least a quarter window of context on each side except at the sequence's ends
  (:func:`~.deepvo_data.window_plan`). Averaging the overlaps was not chosen: the pairs near a window's edge
  have one-sided context, and mixing them in would blur the better central estimate.

Input: two consecutive grayscale frames, downscaled and normalised, stacked as 2 channels; the
network (a FlowNet-layout conv encoder, then the temporal head, → 6-DoF ``[t, rotvec]`` of
``T_t⁻¹ T_{t+1}``) is :class:`~.deepvo_net.DeepVONet`, its options :class:`~.deepvo_config.DeepVOConfig`
and its input frames and windows :mod:`.deepvo_data`. Loss: translation MSE + κ · rotation MSE
(κ = 100, DeepVO's).

Training: Adam (the seed reproduction used Adagrad; ``optimizer: adagrad`` selects it) on windows of
``window`` consecutive pairs, zero LSTM state at each window start, shuffled with a seeded
generator; the epoch with the lowest validation loss is kept. The head's bias starts at the
training split's mean motion (our addition: minutes of CPU training otherwise go on learning the
mean step). At test time the LSTM runs statefully over the whole sequence, ``chunk`` pairs at a
time, each frame decoded once. No pretrained FlowNet weights (none at this width, and the seed
found they made no difference).

Cost (:meth:`DeepVO.cost`): trainable parameters, MACs of one pair at the input size
(:func:`~pairvo.pipelines.baselines.common.count_macs`) and the training wall time (``fit_summary``).
A ``deepvo`` config saves exactly as before the head option (``head`` and ``fc_hidden`` are left
out of its saved and fingerprinted form), and a saved folder without ``head`` loads as ``deepvo``.
"""

from __future__ import annotations

import copy
import csv
import logging
import os
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from pairvo.core.atomic import atomic_dir, atomic_file
from pairvo.core.errors import InputError
from pairvo.models.lit import motion_loss

from .common import (
    BaselineSequence,
    check_saved,
    count_macs,
    count_trainable,
    iter_frames,
    options_config,
    plain,
    read_json,
    write_json,
)
from .deepvo_config import NAMES, DeepVOConfig, Optimizer
from .deepvo_data import normalise_frame, sequence_frames, window_plan, window_starts
from .deepvo_net import DeepVONet, TemporalHead

logger = logging.getLogger("pairvo.baselines.deepvo")

LOSS_COLUMNS = ("epoch", "train_loss", "train_t_mse", "train_r_mse", "val_loss", "val_t_mse", "val_r_mse")


class DeepVO:
    """The CNN-LSTM baseline and its siblings (``config.head``): ``fit`` trains, ``predict`` runs
    statefully (``deepvo``), pair by pair (``cnn_vo``) or window by window (``cnn_bilstm_vo``)."""

    oracle = False
    config_cls = DeepVOConfig

    @property
    def name(self) -> str:
        return NAMES[self.config.head]

    @property
    def description(self) -> str:
        """One line for a report's method table."""
        c = self.config
        if c.head is TemporalHead.NONE:
            return "seed 001: CNN-VO, DeepVO's conv encoder and an MLP per frame pair, no recurrence (stateless)"
        if c.head is TemporalHead.BILSTM:
            return (
                f"seed 001: CNN-BiLSTM-VO, DeepVO's conv encoder and a bidirectional LSTM; offline, not "
                f"streaming (needs future frames): windows of {c.window} pairs at stride {max(1, c.window // 2)}, "
                f"each pair from the window where it is most central"
            )
        return "seed 002: DeepVO-style CNN-LSTM on raw frame pairs"

    def __init__(self, config: DeepVOConfig | dict | None = None):
        self.config = config if isinstance(config, DeepVOConfig) else options_config(DeepVOConfig, config)
        torch.manual_seed(self.config.seed)
        self.net = DeepVONet(self.config)
        self.history: list[dict] = []
        self.fit_summary: dict = {}

    # ---------------------------------------------------------------- training
    def _batches(self, data: list[tuple[np.ndarray, np.ndarray]], starts: list[tuple[int, int]], order: np.ndarray):
        L = self.config.window
        for b in range(0, len(order), self.config.batch_size):
            xs, ys, vs = [], [], []
            for k in order[b : b + self.config.batch_size]:
                si, s0 = starts[k]
                frames, target = data[si]
                n = min(L, len(target) - s0)
                x = np.zeros((L, 2) + frames.shape[1:], np.float32)
                x[:n, 0], x[:n, 1] = frames[s0 : s0 + n], frames[s0 + 1 : s0 + n + 1]
                y = np.zeros((L, 6), np.float32)
                y[:n] = target[s0 : s0 + n]
                v = np.zeros(L, bool)
                v[:n] = True
                xs.append(x)
                ys.append(y)
                vs.append(v)
            yield torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ys)), torch.from_numpy(np.stack(vs))

    def _epoch(self, data, starts, order, opt=None) -> tuple[float, float, float]:
        """One pass; trains when ``opt``. Returns pair-weighted (loss, t_mse, r_mse)."""
        self.net.train(opt is not None)
        tot, n_tot = np.zeros(3), 0
        for x, y, v in self._batches(data, starts, order):
            with torch.set_grad_enabled(opt is not None):
                pred, _ = self.net(x)
                loss, t_mse, r_mse = motion_loss(pred, y, v, self.config.kappa)
            if opt is not None:
                opt.zero_grad()
                loss.backward()
                if self.config.grad_clip > 0:
                    nn.utils.clip_grad_norm_(self.net.parameters(), self.config.grad_clip)
                opt.step()
            n = int(v.sum())
            tot += n * np.array([loss.item(), t_mse.item(), r_mse.item()])
            n_tot += n
        return tuple(tot / max(n_tot, 1))

    @staticmethod
    def _data(seqs: list[BaselineSequence], cfg: DeepVOConfig) -> list[tuple[np.ndarray, np.ndarray]]:
        out = []
        for s in seqs:
            if s.tensors.target is None or not np.isfinite(s.tensors.target).all():
                raise InputError(None, f"sequence {s.name} has no (finite) ground-truth motion to train on")
            out.append((sequence_frames(s, cfg), s.tensors.target.astype(np.float32)))
        return out

    def fit(
        self,
        train: list[BaselineSequence],
        val: list[BaselineSequence],
        out_dir: str | os.PathLike | None = None,
        progress: bool = False,
    ) -> DeepVO:
        """Train ``epochs`` epochs, keep the best validation epoch; writes ``loss.csv`` to ``out_dir``."""
        if not train:
            raise ValueError("the training split has no sequences")
        cfg = self.config
        t_start = time.perf_counter()
        torch.manual_seed(cfg.seed)
        self.net = DeepVONet(cfg)
        tr, va = self._data(train, cfg), self._data(val, cfg)
        if cfg.init_bias_to_mean:
            with torch.no_grad():
                self.net.head.bias.copy_(torch.from_numpy(np.concatenate([t for _, t in tr]).mean(0)))
        tr_starts = [(i, s) for i, (_, t) in enumerate(tr) for s in window_starts(len(t), cfg.window, cfg.stride)]
        va_starts = [(i, s) for i, (_, t) in enumerate(va) for s in window_starts(len(t), cfg.window, cfg.window)]
        opt_cls = torch.optim.Adam if cfg.optimizer is Optimizer.ADAM else torch.optim.Adagrad
        opt = opt_cls(self.net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        rng = np.random.default_rng(cfg.seed)
        best, best_loss, best_epoch = None, float("inf"), 0
        self.history = []
        epochs = range(1, cfg.epochs + 1)
        if progress:
            epochs = tqdm(epochs, desc=self.name, unit="epoch")
        for epoch in epochs:
            train_m = self._epoch(tr, tr_starts, rng.permutation(len(tr_starts)), opt)
            val_m = self._epoch(va, va_starts, np.arange(len(va_starts))) if va_starts else (float("nan"),) * 3
            row = dict(zip(LOSS_COLUMNS, (epoch, *map(float, train_m), *map(float, val_m))))
            self.history.append(row)
            logger.debug("%s epoch %d: train %.5f val %.5f", self.name, epoch, train_m[0], val_m[0])
            score = val_m[0] if va_starts else train_m[0]
            if score < best_loss:
                best_loss, best_epoch, best = score, epoch, copy.deepcopy(self.net.state_dict())
        if best is not None:
            self.net.load_state_dict(best)
        self.net.eval()
        self.fit_summary = {
            "best_epoch": best_epoch,
            "best_val_loss": best_loss,
            "epochs_run": cfg.epochs,
            "train_pairs": int(sum(len(t) for _, t in tr)),
            "train_windows": len(tr_starts),
            "parameters": count_trainable(self.net),
            "wall_time_s": time.perf_counter() - t_start,
            "threads": torch.get_num_threads(),
            "train_sequences": [s.name for s in train],
            "val_sequences": [s.name for s in val],
        }
        if out_dir is not None:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
            self.write_loss_csv(Path(out_dir) / "loss.csv")
        return self

    def write_loss_csv(self, path: Path) -> Path:
        """Per-epoch losses (``LOSS_COLUMNS``), written atomically."""
        with atomic_file(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=LOSS_COLUMNS)
            w.writeheader()
            w.writerows(self.history)
        return path

    # ---------------------------------------------------------------- inference
    @torch.no_grad()
    def predict(self, seq: BaselineSequence, chunk: int | None = None, stride: int | None = None) -> np.ndarray:
        """(P, 6) float64 relative motions, the LSTM state carried over the whole sequence; frames
        are streamed (decoded once, ``chunk + 1`` held at a time). ``cnn_vo``: the same, each pair
        on its own. ``cnn_bilstm_vo``: windowed (:func:`~.deepvo_data.window_plan`, ``stride`` pairs between
        window starts, default half a window; ``chunk`` unused), ``window + 1`` frames held."""
        if self.config.head is TemporalHead.BILSTM:
            return self._predict_windowed(seq, stride)
        self.net.eval()
        chunk = chunk or self.config.chunk
        size = (self.config.width, self.config.height)
        state, out, buf = None, [], []
        for img in iter_frames(seq, size):
            buf.append(normalise_frame(img, size))
            if len(buf) == chunk + 1:
                motion, state = self._step(buf, state)
                out.append(motion)
                buf = buf[-1:]
        if len(buf) > 1:
            motion, state = self._step(buf, state)
            out.append(motion)
        return np.concatenate(out) if out else np.zeros((0, 6))

    def _predict_windowed(self, seq: BaselineSequence, stride: int | None) -> np.ndarray:
        self.net.eval()
        n_pairs = len(seq)
        starts, owner, length = window_plan(n_pairs, self.config.window, stride)
        size = (self.config.width, self.config.height)
        out = np.full((n_pairs, 6), np.nan)
        buf, first, k = [], 0, 0  # buf holds frames first, first + 1, …
        for img in iter_frames(seq, size):
            if k == len(starts):
                break
            buf.append(normalise_frame(img, size))
            while k < len(starts) and first + len(buf) >= starts[k] + length + 1:
                s = starts[k]
                motion, _ = self._step(buf[s - first : s - first + length + 1], None)
                mine = np.nonzero(owner[s : s + length] == k)[0]
                out[s + mine] = motion[mine]
                k += 1
                nxt = starts[k] if k < len(starts) else s + length
                buf, first = buf[nxt - first :], nxt
        if k < len(starts):
            raise InputError(None, f"{seq.name}: the frame source ended before the sequence's {n_pairs + 1} frames")
        return out

    def _step(self, buf: list[np.ndarray], state):
        f = torch.from_numpy(np.stack(buf))
        motion, state = self.net(torch.stack([f[:-1], f[1:]], 1)[None], state)
        return motion[0].double().numpy(), state

    # ---------------------------------------------------------------- cost
    def cost(self) -> dict:
        """The paper-style cost of the method: ``parameters`` (trainable), ``macs_per_pair``
        (multiply-accumulates of the network for one pair at its input size, one pass),
        ``passes_per_pair`` (network passes :meth:`predict` spends per pair, for long sequences:
        1, or window / stride for ``cnn_bilstm_vo``), ``train_wall_time_s`` (None if not fitted
        here or before this was recorded), ``input`` (what one pair is), ``uses_feature_stage``
        (whether it needs pairvo's matched-pair features first: no, it reads raw frames)."""
        c = self.config
        passes = 1.0
        if c.head is TemporalHead.BILSTM:
            passes = c.window / max(1, c.window // 2)
        return {
            "parameters": count_trainable(self.net),
            "macs_per_pair": count_macs(self.net, (1, 1, 2, c.height, c.width)),
            "passes_per_pair": passes,
            "train_wall_time_s": self.fit_summary.get("wall_time_s"),
            "input": f"2 grayscale frames, {c.width}×{c.height}",
            "uses_feature_stage": False,
        }

    # ---------------------------------------------------------------- persistence
    def save(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        with atomic_dir(path) as tmp:
            torch.save(
                {"name": self.name, "config": plain(self.config), "state_dict": self.net.state_dict()}, tmp / "model.pt"
            )
            write_json(tmp / "baseline.json", {"name": self.name, "config": self.config, "fit": self.fit_summary})
            self.write_loss_csv(tmp / "loss.csv")
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> DeepVO:
        path = Path(path)
        meta = read_json(path / "baseline.json", "baseline.json")
        if meta.get("name") not in NAMES.values():
            check_saved(meta, NAMES[TemporalHead.LSTM], path / "baseline.json")
        if not (path / "model.pt").is_file():
            raise InputError(path / "model.pt", "missing DeepVO weights")
        blob = torch.load(path / "model.pt", map_location="cpu", weights_only=True)
        obj = cls(blob["config"])
        check_saved(meta, obj.name, path / "baseline.json")
        obj.net.load_state_dict(blob["state_dict"])
        obj.net.eval()
        obj.fit_summary = meta.get("fit", {})
        loss_csv = path / "loss.csv"
        if loss_csv.is_file():
            with open(loss_csv, newline="", encoding="utf-8") as fh:
                obj.history = [
                    {k: (int(v) if k == "epoch" else float(v)) for k, v in r.items()} for r in csv.DictReader(fh)
                ]
        return obj
