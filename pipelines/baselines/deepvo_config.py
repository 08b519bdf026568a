"""The options of the DeepVO family (:mod:`.deepvo`): :class:`DeepVOConfig`, its optimizer and the
baseline's name for each temporal head (:data:`NAMES`).

``head`` picks the sibling (``lstm`` → ``deepvo``, ``none`` → ``cnn_vo``, ``bilstm`` →
``cnn_bilstm_vo``); the options that do not apply to a head are left out of its saved and
fingerprinted form (:meth:`DeepVOConfig.plain_omit`), so a ``deepvo`` config saves exactly as before
the head option.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Annotated

from pairvo.core.config import Range, check_ranges
from pairvo.core.errors import FieldError

from .deepvo_net import FLOWNET_LAYOUT, TemporalHead


class Optimizer(str, Enum):
    ADAM = "adam"
    ADAGRAD = "adagrad"


#: the baseline's name for each temporal head
NAMES = {TemporalHead.LSTM: "deepvo", TemporalHead.NONE: "cnn_vo", TemporalHead.BILSTM: "cnn_bilstm_vo"}


#: a size or a count (at least 1)
Size = Annotated[int, Range(ge=1)]


@dataclass
class DeepVOConfig:
    width: Size = 160
    height: Size = 48
    #: one per FLOWNET_LAYOUT
    channels: list[Size] = field(default_factory=lambda: [8, 16, 32, 32, 48, 48, 64, 64, 96])
    conv_dropout: Annotated[float, Range(ge=0, lt=1)] = 0.1
    lstm_hidden: Size = 64
    lstm_layers: Size = 2
    lstm_dropout: Annotated[float, Range(ge=0, lt=1)] = 0.2
    kappa: float = 100.0
    optimizer: Optimizer = Optimizer.ADAM
    lr: float = 0.001
    weight_decay: float = 0.0
    grad_clip: float = 1.0  # max gradient norm; <= 0: none
    epochs: Size = 8  # a few CPU minutes on the demo set (~600 train pairs); raise for the full run
    window: Size = 8  # pairs per training window
    stride: Size = 4
    batch_size: Size = 8
    seed: Annotated[int, Range(ge=0)] = 0
    init_bias_to_mean: bool = True
    chunk: Size = 64  # pairs per forward pass at test time (state carried across chunks)
    head: TemporalHead = TemporalHead.LSTM  # lstm: deepvo, none: cnn_vo, bilstm: cnn_bilstm_vo
    fc_hidden: Size = 64  # head none: width of the per-pair hidden layer

    def __post_init__(self):
        self.optimizer = Optimizer(self.optimizer)
        self.head = TemporalHead(self.head)
        check_ranges(self)
        self.channels = [int(c) for c in self.channels]
        if len(self.channels) != len(FLOWNET_LAYOUT):
            raise FieldError(
                "channels", f"needs {len(FLOWNET_LAYOUT)} entries (FlowNet's conv1…conv6), got {len(self.channels)}"
            )

    def plain_omit(self) -> set[str]:
        """Options that do not apply to this head, left out of the saved / fingerprinted config
        (so a ``deepvo`` config's form is the one from before the head option)."""
        skip = {"head"} if self.head is TemporalHead.LSTM else set()
        return skip | ({"fc_hidden"} if self.head is not TemporalHead.NONE else set())
