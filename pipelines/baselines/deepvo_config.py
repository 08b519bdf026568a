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

from pairvo.core.errors import ConfigError

from .deepvo_net import FLOWNET_LAYOUT, TemporalHead


class Optimizer(str, Enum):
    ADAM = "adam"
    ADAGRAD = "adagrad"


#: the baseline's name for each temporal head
NAMES = {TemporalHead.LSTM: "deepvo", TemporalHead.NONE: "cnn_vo", TemporalHead.BILSTM: "cnn_bilstm_vo"}


@dataclass
class DeepVOConfig:
    width: int = 160
    height: int = 48
    channels: list = field(default_factory=lambda: [8, 16, 32, 32, 48, 48, 64, 64, 96])  # one per FLOWNET_LAYOUT
    conv_dropout: float = 0.1
    lstm_hidden: int = 64
    lstm_layers: int = 2
    lstm_dropout: float = 0.2
    kappa: float = 100.0
    optimizer: Optimizer = Optimizer.ADAM
    lr: float = 0.001
    weight_decay: float = 0.0
    grad_clip: float = 1.0  # max gradient norm; <= 0: none
    epochs: int = 8  # a few CPU minutes on the demo set (~600 train pairs); raise for the full run
    window: int = 8  # pairs per training window
    stride: int = 4
    batch_size: int = 8
    seed: int = 0
    init_bias_to_mean: bool = True
    chunk: int = 64  # pairs per forward pass at test time (state carried across chunks)
    head: TemporalHead = TemporalHead.LSTM  # lstm: deepvo, none: cnn_vo, bilstm: cnn_bilstm_vo
    fc_hidden: int = 64  # head none: width of the per-pair hidden layer

    def __post_init__(self):
        self.optimizer = Optimizer(self.optimizer)
        self.head = TemporalHead(self.head)
        self.channels = [int(c) for c in self.channels]
        if len(self.channels) != len(FLOWNET_LAYOUT):
            raise ConfigError(
                f"deepvo.channels needs {len(FLOWNET_LAYOUT)} entries (FlowNet's conv1…conv6), got {len(self.channels)}"
            )
        for k in (
            "width",
            "height",
            "lstm_hidden",
            "lstm_layers",
            "epochs",
            "window",
            "stride",
            "batch_size",
            "chunk",
            "fc_hidden",
        ):
            if int(getattr(self, k)) < 1:
                raise ConfigError(f"deepvo.{k} must be >= 1, got {getattr(self, k)}")

    def plain_omit(self) -> set[str]:
        """Options that do not apply to this head, left out of the saved / fingerprinted config
        (so a ``deepvo`` config's form is the one from before the head option)."""
        skip = {"head"} if self.head is TemporalHead.LSTM else set()
        return skip | ({"fc_hidden"} if self.head is not TemporalHead.NONE else set())
