"""The training options of :func:`pairvo.models.train.fit`: a dataclass with no torch import, so a scenario
config (``configs/scenarios/*.yaml``, :mod:`pairvo.pipelines.training.scenario`) is checked against it when
it is read, before Lightning is loaded. Not frozen: code that trains (the tests, the benchmarks)
builds one and adjusts it; the scenario config that holds one copies it on every override."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: the largest Adam learning rate and batch size (windows) a run may ask for
MAX_LR, MAX_BATCH_SIZE = 1.0, 1_000_000
#: what ``TrainConfig.threshold`` is compared with (see :class:`pairvo.models.lit.ThresholdStopping`)
THRESHOLD_SCALES = ("absolute", "initial", "first_epoch")


@dataclass
class TrainConfig:
    """How one MotionNet is trained: optimiser, loss weights, stop rules, windows, seed."""

    lr: float = 0.003  # the paper's Adam learning rate
    kappa: float = 100.0  # rotation weight in the loss (DeepVO used 100)
    log_step_weight: float = 0.0  # weight of the log step-length error (see pairvo.models.lit.motion_loss)
    rule_deviation_weight: float = 0.0  # L1 weight on the learned log ratio to the road-plane rule (pairvo.models.lit)
    weight_decay: float = 0.0
    max_epochs: int = 60  # guard
    threshold: float = 0.0  # the paper's rule: stop once the monitored loss (on threshold_scale) is below this
    #: what ``threshold`` is compared with: ``absolute`` (the monitored loss itself), ``initial`` (the
    #: loss over the untrained model's, the road-plane rule's) or ``first_epoch`` (over the first
    #: epoch's): ratios a run can reach whatever the data's units and noise floor
    threshold_scale: str = "absolute"
    patience: int = 12  # guard: epochs without improvement
    monitor: str = "val_loss"
    window: int = 16  # pairs per training window
    stride: int = 8
    batch_size: int = 16
    seed: int = 0
    net: dict[str, Any] = field(default_factory=dict)  # MotionNetConfig fields other than the input sizes
    trainer: dict[str, Any] = field(default_factory=dict)  # any Lightning Trainer argument (accelerator, devices, …)

    def __post_init__(self) -> None:
        if not 0.0 < self.lr <= MAX_LR:  # 1e300 overflowed torch's float (a traceback), NaN fails too
            raise ValueError(f"lr must be in (0, {MAX_LR:g}] (Adam diverges above), got {self.lr!r}")
        if not 1 <= self.batch_size <= MAX_BATCH_SIZE:  # 1e20 was a traceback in itertools.islice
            raise ValueError(f"batch_size must be 1 to {MAX_BATCH_SIZE} windows, got {self.batch_size!r}")
        if self.threshold_scale not in THRESHOLD_SCALES:
            raise ValueError(f"threshold_scale must be one of {list(THRESHOLD_SCALES)}, got {self.threshold_scale!r}")
