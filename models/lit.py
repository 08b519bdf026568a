"""Training wrapper: a LightningModule around :class:`~pairvo.models.net.MotionNet`, and the stop rules.

Inference and export use only the plain module (``LitMotionModel.net``).
"""

from __future__ import annotations

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback

from pairvo.core.config import build

from .net import MotionNet, MotionNetConfig
from .train_config import THRESHOLD_SCALES

#: pairs moving less than this (m) carry no scale information for the log-step term
MIN_STEP_FOR_SCALE = 0.05


def motion_loss(
    pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor, kappa: float, log_step_weight: float = 0.0
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Translation MSE + κ · rotation MSE (+ λ · MSE of the log step length) over valid pairs.

    The log-step term scores the step length's *ratio* to the truth: the MSE alone, fed a noisy
    per-pair scale cue such as the ground-plane step, learns to shrink it (errors-in-variables
    attenuation — measured: models predicted 0.74–0.92 of the true speed); a log error is
    unbiased for multiplicative noise and weighs a slow park like a fast road.
    ``pred, target``: (B, L, 6); ``valid``: (B, L) bool (padding of short windows is False).
    Returns (loss, translation MSE, rotation MSE).
    """
    w = valid.to(pred.dtype).unsqueeze(-1)
    n = w.sum().clamp_min(1.0)
    err = (pred - target) ** 2 * w
    t_mse = err[..., :3].sum() / (3 * n)
    r_mse = err[..., 3:].sum() / (3 * n)
    loss = t_mse + kappa * r_mse
    if log_step_weight > 0:
        gt_step = target[..., :3].norm(dim=-1)
        moving = valid & (gt_step > MIN_STEP_FOR_SCALE)
        if moving.any():
            pred_step = pred[..., :3].norm(dim=-1).clamp_min(1e-4)
            loss = loss + log_step_weight * ((pred_step.log() - gt_step.clamp_min(1e-4).log())[moving] ** 2).mean()
    return loss, t_mse, r_mse


def rule_deviation(log_ratio: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean |log ratio| to the road-plane rule over valid pairs; ``log_ratio``, ``valid`` (B, L)."""
    w = valid.to(log_ratio.dtype)
    return (log_ratio.abs() * w).sum() / w.sum().clamp_min(1.0)


class LitMotionModel(L.LightningModule):
    def __init__(
        self,
        net_config: dict,
        lr: float = 0.003,
        kappa: float = 100.0,
        weight_decay: float = 0.0,
        log_step_weight: float = 0.0,
        rule_deviation_weight: float = 0.0,
    ):
        super().__init__()
        self.save_hyperparameters()
        self.net = MotionNet(build(MotionNetConfig, net_config, what="net"))  # checked as a config file's net:
        self.lr, self.kappa, self.weight_decay = lr, kappa, weight_decay
        self.log_step_weight, self.rule_deviation_weight = log_step_weight, rule_deviation_weight

    def forward(self, tokens, mask, pairs, state=None):
        return self.net(tokens, mask, pairs, state)

    def _shared(self, batch, stage: str) -> torch.Tensor:
        pred, _, log_ratio = self.net.forward_with_ratio(batch["tokens"], batch["mask"], batch["pairs"])
        loss, t_mse, r_mse = motion_loss(pred, batch["target"], batch["valid"], self.kappa, self.log_step_weight)
        if self.rule_deviation_weight > 0:
            # L1 on the learned log ratio to the road-plane rule: a correction is learned only
            # where it gains more than the weight / 2 in log step; the small biases a renderer's
            # cue has (2–5 % by day) are not, since real streets do not share them
            loss = loss + self.rule_deviation_weight * rule_deviation(log_ratio, batch["valid"])
        bs = batch["tokens"].shape[0]
        self.log(f"{stage}_loss", loss, prog_bar=True, on_epoch=True, on_step=False, batch_size=bs)
        self.log(f"{stage}_t_mse", t_mse, on_epoch=True, on_step=False, batch_size=bs)
        self.log(f"{stage}_r_mse", r_mse, on_epoch=True, on_step=False, batch_size=bs)
        return loss

    def training_step(self, batch, batch_idx):
        return self._shared(batch, "train")

    def validation_step(self, batch, batch_idx):
        self._shared(batch, "val")

    def configure_optimizers(self):
        return torch.optim.Adam(self.parameters(), lr=self.lr, weight_decay=self.weight_decay)


class ThresholdStopping(Callback):
    """The paper's rule: stop as soon as the monitored loss falls below ``threshold``.

    ``scale="initial"`` compares the loss divided by ``reference`` (the untrained model's loss, set
    before training), ``scale="first_epoch"`` divided by the first epoch's (taken as the reference
    when it is logged): an absolute threshold depends on the data's units and noise floor, so one
    value either never fires or fires at once; a ratio to a starting point is reachable on any
    corpus. Lightning's own ``EarlyStopping`` (patience) and ``max_epochs`` stay on as guards;
    :func:`stop_reason` says which rule ended a run.
    """

    def __init__(self, monitor: str = "val_loss", threshold: float = 0.0, scale: str = "absolute"):
        if scale not in THRESHOLD_SCALES:
            raise ValueError(f"threshold_scale must be one of {list(THRESHOLD_SCALES)}, got {scale!r}")
        self.monitor, self.threshold, self.scale = monitor, threshold, scale
        #: the divisor of ``scale="initial"`` (the untrained model's monitored loss)
        self.reference: float | None = None
        self.fired_epoch: int | None = None
        self.fired_value: float | None = None

    def scaled(self, value: float) -> float:
        """``value`` on the rule's scale (the loss, or its ratio to :attr:`reference`)."""
        if self.scale == "absolute":
            return value
        if not self.reference or not self.reference > 0:
            return float("inf")  # no usable reference: the rule cannot fire, the guards stop the run
        return value / self.reference

    def _check(self, trainer: L.Trainer) -> None:
        value = trainer.callback_metrics.get(self.monitor)
        if value is None or trainer.sanity_checking:
            return
        if self.scale == "first_epoch" and self.reference is None:
            self.reference = float(value)
            return  # the first epoch is the reference: the rule can fire from the second on
        if self.scaled(float(value)) < self.threshold:
            self.fired_epoch, self.fired_value = trainer.current_epoch, float(value)
            trainer.should_stop = True

    def on_validation_epoch_end(self, trainer, pl_module):
        self._check(trainer)

    def on_train_epoch_end(self, trainer, pl_module):
        if not self.monitor.startswith("val"):
            self._check(trainer)

    def state_dict(self):
        return {"fired_epoch": self.fired_epoch, "fired_value": self.fired_value, "reference": self.reference}

    def load_state_dict(self, state):
        self.fired_epoch, self.fired_value = state["fired_epoch"], state["fired_value"]
        self.reference = state.get("reference")


def stop_reason(trainer: L.Trainer, threshold: ThresholdStopping, patience) -> dict:
    """Which rule ended training: ``threshold``, ``patience``, ``max_epochs`` (or ``max_time``)."""
    if threshold.fired_epoch is not None:
        assert threshold.fired_value is not None  # set with fired_epoch
        return {
            "rule": "threshold",
            "epoch": threshold.fired_epoch,
            "value": threshold.fired_value,
            "threshold": threshold.threshold,
            "threshold_scale": threshold.scale,
            "reference": threshold.reference,
            "scaled_value": threshold.scaled(threshold.fired_value),
            "monitor": threshold.monitor,
        }
    if patience is not None and patience.stopped_epoch > 0:
        return {
            "rule": "patience",
            "epoch": int(patience.stopped_epoch),
            "patience": patience.patience,
            "best": float(patience.best_score),
            "monitor": patience.monitor,
        }
    if trainer.max_epochs is not None and trainer.current_epoch >= trainer.max_epochs:
        return {"rule": "max_epochs", "epoch": trainer.current_epoch - 1, "max_epochs": trainer.max_epochs}
    return {"rule": "other", "epoch": trainer.current_epoch}
