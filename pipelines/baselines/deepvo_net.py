"""The network of the DeepVO family (:mod:`.deepvo`): a FlowNet-layout conv encoder and a temporal head.

Input: two consecutive grayscale frames, downscaled (INTER_AREA) to ``width × height`` and
normalised to [−0.5, 0.5] as in the seed, stacked as 2 channels. A FlowNet-layout conv stack
(conv1 7×7/2, conv2 5×5/2, conv3 5×5/2, conv3_1, conv4 /2, conv4_1, conv5 /2, conv5_1, conv6 /2;
each Conv2d → BatchNorm2d → LeakyReLU → Dropout, as the seed) with far fewer channels than
FlowNet's 64…1024 so it trains on a CPU, then (``deepvo``) a 2-layer LSTM and a linear head → 6-DoF
``[t, rotvec]`` of ``T_t⁻¹ T_{t+1}``. The other heads (:class:`TemporalHead`): ``none``, conv
features → ``Linear(fc_hidden)`` → LeakyReLU → ``Linear(6)`` per pair; ``bilstm``, a bidirectional
LSTM (``lstm_hidden`` per direction) over the window.
"""

from __future__ import annotations

from enum import Enum
from typing import TYPE_CHECKING

import torch
from torch import nn

if TYPE_CHECKING:  # the config imports this module's layout and heads
    from .deepvo_config import DeepVOConfig

#: FlowNet's conv layout: (kernel, stride) of conv1, conv2, conv3, conv3_1, conv4, conv4_1, conv5, conv5_1, conv6
FLOWNET_LAYOUT = ((7, 2), (5, 2), (5, 2), (3, 1), (3, 2), (3, 1), (3, 2), (3, 1), (3, 2))


class TemporalHead(str, Enum):
    """What follows the conv encoder: DeepVO's LSTM, nothing (a per-pair MLP), or a bidirectional LSTM."""

    LSTM = "lstm"
    NONE = "none"
    BILSTM = "bilstm"


class DeepVONet(nn.Module):
    """(B, L, 2, H, W) stacked frame pairs → (B, L, 6) motions, plus the LSTM state (None for the
    heads ``none`` and ``bilstm``: nothing is carried to the next call)."""

    def __init__(self, cfg: DeepVOConfig):
        super().__init__()
        layers, c_in = [], 2
        for (k, s), c in zip(FLOWNET_LAYOUT, cfg.channels):
            layers += [
                nn.Conv2d(c_in, c, k, s, k // 2, bias=False),
                nn.BatchNorm2d(c),
                nn.LeakyReLU(0.1, inplace=True),
                nn.Dropout(cfg.conv_dropout),
            ]
            c_in = c
        self.cnn = nn.Sequential(*layers)
        with torch.no_grad():
            n_feat = self.cnn(torch.zeros(1, 2, cfg.height, cfg.width)).numel()
        self.kind = cfg.head
        if cfg.head is TemporalHead.NONE:
            self.rnn = None
            self.fc = nn.Sequential(nn.Linear(n_feat, cfg.fc_hidden), nn.LeakyReLU(0.1, inplace=True))
            self.head = nn.Linear(cfg.fc_hidden, 6)
        else:
            bi = cfg.head is TemporalHead.BILSTM
            self.rnn = nn.LSTM(
                n_feat,
                cfg.lstm_hidden,
                cfg.lstm_layers,
                batch_first=True,
                dropout=cfg.lstm_dropout if cfg.lstm_layers > 1 else 0.0,
                bidirectional=bi,
            )
            self.head = nn.Linear(cfg.lstm_hidden * (2 if bi else 1), 6)

    def forward(
        self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None = None
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor] | None]:
        B, L = x.shape[:2]
        f = self.cnn(x.reshape(B * L, *x.shape[2:])).reshape(B, L, -1)
        if self.rnn is None:
            return self.head(self.fc(f)), None
        if self.kind is TemporalHead.BILSTM:
            h, _ = self.rnn(f)  # the whole window both ways; no state across calls
            return self.head(h), None
        h, state = self.rnn(f, state)
        return self.head(h), state
