"""The training options of :func:`pairvo.models.train.fit`: a dataclass with no torch import, so a scenario
config (``configs/scenarios/*.yaml``, :mod:`pairvo.pipelines.training.scenario`) is checked against it when
it is read, before Lightning is loaded. Not frozen: code that trains (the tests, the benchmarks)
builds one and adjusts it; the scenario config that holds one copies it on every override."""

from __future__ import annotations

import typing
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

from pairvo.core.config import Range, check_ranges

#: the largest Adam learning rate and batch size (windows) a run may ask for
MAX_LR, MAX_BATCH_SIZE = 1.0, 1_000_000
#: what ``TrainConfig.threshold`` is compared with (see :class:`pairvo.models.lit.ThresholdStopping`)
ThresholdScale = Literal["absolute", "initial", "first_epoch"]
THRESHOLD_SCALES: tuple[str, ...] = typing.get_args(ThresholdScale)


@dataclass
class TrainConfig:
    """How one MotionNet is trained: optimiser, loss weights, stop rules, windows, seed."""

    #: the paper's Adam learning rate (1e300 overflowed torch's float: a traceback)
    lr: Annotated[float, Range(gt=0, le=MAX_LR, why="Adam diverges above")] = 0.003
    kappa: Annotated[float, Range(ge=0)] = 100.0  # rotation weight in the loss (DeepVO used 100)
    #: weight of the log step-length error (see pairvo.models.lit.motion_loss)
    log_step_weight: Annotated[float, Range(ge=0)] = 0.0
    #: L1 weight on the learned log ratio to the road-plane rule (pairvo.models.lit)
    rule_deviation_weight: Annotated[float, Range(ge=0)] = 0.0
    weight_decay: Annotated[float, Range(ge=0)] = 0.0
    #: share of each training sequence's frames read as unreadable (runs of 1 to ``unreadable_run``
    #: frames, drawn from ``seed``; pairvo.models.data.FrameDrop), so the network's rotation over
    #: flagged pairs is trained on such pairs; validation reads every frame
    unreadable_frames: Annotated[float, Range(ge=0, le=0.5)] = 0.0
    unreadable_run: Annotated[int, Range(ge=1)] = 3
    max_epochs: Annotated[int, Range(ge=1)] = 60  # guard
    threshold: float = 0.0  # the paper's rule: stop once the monitored loss (on threshold_scale) is below this
    #: what ``threshold`` is compared with: ``absolute`` (the monitored loss itself), ``initial`` (the
    #: loss over the untrained model's, the road-plane rule's) or ``first_epoch`` (over the first
    #: epoch's): ratios a run can reach whatever the data's units and noise floor
    threshold_scale: ThresholdScale = "absolute"
    patience: Annotated[int, Range(ge=0)] = 12  # guard: epochs without improvement
    monitor: str = "val_loss"
    window: Annotated[int, Range(ge=1)] = 16  # pairs per training window
    stride: Annotated[int, Range(ge=1)] = 8
    #: windows per batch (1e20 was a traceback in itertools.islice)
    batch_size: Annotated[int, Range(ge=1, le=MAX_BATCH_SIZE, unit="windows")] = 16
    seed: Annotated[int, Range(ge=0)] = 0
    net: dict[str, Any] = field(default_factory=dict)  # MotionNetConfig fields other than the input sizes
    trainer: dict[str, Any] = field(default_factory=dict)  # any Lightning Trainer argument (accelerator, devices, …)

    def __post_init__(self) -> None:
        check_ranges(self)
