"""The plain ``nn.Module`` of pairvo: matched-pair sentences → relative 6-DoF motion.

One frame pair is a *sentence*: up to ``N`` match tokens (each a feature vector, with a mask
for padding) plus the pair's own columns (match counts, essential-matrix rotation and
translation direction, median flow, brightness, blur, status). The network

1. encodes each token with a shared MLP and pools over the valid tokens (masked mean and max),
   so the order of the matches does not matter and a pair with zero matches is a valid input;
2. joins the pooled vector with the embedded pair columns;
3. runs an LSTM over consecutive pairs (the state is carried across calls, so a sequence of
   any length is processed window by window or pair by pair with identical results);
4. outputs translation (m) and rotation vector (rad) of ``T_t⁻¹·T_{t+1}``.

With ``geometry_prior`` the head is residual to the pair's own geometry: the rotation output
is the essential-matrix rotation plus a learned correction, and the translation is a learned
positive step length along the essential-matrix direction plus a correction. The LSTM then has
to learn what geometry cannot give a monocular camera — scale, and what to trust when the
geometry failed (flagged pairs, whose prior columns are zero). Lengths are in units of the
camera's height above the road (the road-plane cue's unit): metres enter only when the caller
multiplies the translation by the height (``pairvo.models.train.predict_sequence``, ``vo-infer``).

Normalisation statistics are buffers of the module, so a checkpoint or an ONNX export carries
them and inference needs nothing else.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .net_config import MotionNetConfig

LSTMState = tuple[torch.Tensor, torch.Tensor]


class MotionNet(nn.Module):
    """Sentences of match tokens → relative motion, statefully over pairs.

    Inputs of :meth:`forward`:
        tokens: (B, L, N, token_dim) raw token features (normalised inside)
        mask:   (B, L, N) bool, True for real tokens
        pairs:  (B, L, pair_dim) raw pair columns (normalised inside)
        state:  optional LSTM state ``(h, c)``, each (layers, B, lstm_hidden)
    Returns ``(motion (B, L, 6), state)`` with motion = ``[tx, ty, tz, rx, ry, rz]``.
    """

    # the normalisation buffers (registered in __init__)
    token_mean: torch.Tensor
    token_std: torch.Tensor
    pair_mean: torch.Tensor
    pair_std: torch.Tensor
    target_std: torch.Tensor

    def __init__(self, cfg: MotionNetConfig):
        super().__init__()
        self.cfg = cfg
        self.register_buffer("token_mean", torch.zeros(cfg.token_dim))
        self.register_buffer("token_std", torch.ones(cfg.token_dim))
        self.register_buffer("pair_mean", torch.zeros(cfg.pair_dim))
        self.register_buffer("pair_std", torch.ones(cfg.pair_dim))
        self.register_buffer("target_std", torch.ones(6))
        in_dim = 0
        if cfg.use_tokens:
            self.token_mlp = nn.Sequential(
                nn.Linear(cfg.token_dim, cfg.token_hidden),
                nn.ReLU(),
                nn.Linear(cfg.token_hidden, cfg.token_out),
                nn.ReLU(),
            )
            in_dim += 2 * cfg.token_out + 1  # mean pool, max pool, log token count
        if cfg.use_pair_columns:
            self.pair_mlp = nn.Sequential(nn.Linear(cfg.pair_dim, cfg.pair_hidden), nn.ReLU())
            in_dim += cfg.pair_hidden
        if in_dim == 0:
            raise ValueError("the model needs tokens or pair columns (or both)")
        self.lstm = nn.LSTM(
            in_dim,
            cfg.lstm_hidden,
            num_layers=cfg.lstm_layers,
            batch_first=True,
            dropout=cfg.dropout if cfg.lstm_layers > 1 else 0.0,
        )
        self.head = nn.Sequential(nn.Linear(cfg.lstm_hidden, 64), nn.ReLU(), nn.Linear(64, 7))
        if cfg.geometry_prior:
            # Start exactly at the geometry: zero corrections, so early training cannot add noise
            # to the essential-matrix rotation (0.05° median) while it learns the scale.
            last = self.head[-1]
            assert isinstance(last, nn.Linear)  # the head ends in its output Linear
            nn.init.zeros_(last.weight)
            nn.init.zeros_(last.bias)

    def set_normalization(self, token_mean, token_std, pair_mean, pair_std, target_std) -> None:
        """Store statistics of the training split (std clamped away from 0)."""
        for name, value in [
            ("token_mean", token_mean),
            ("token_std", token_std),
            ("pair_mean", pair_mean),
            ("pair_std", pair_std),
            ("target_std", target_std),
        ]:
            value = torch.as_tensor(value, dtype=torch.float32)
            if name.endswith("std"):
                # a column constant in training stays unscaled: dividing by ~0 would blow up any
                # deviation at test time (a status never seen in training, say)
                value = torch.where(value < 1e-4, torch.ones_like(value), value)
            getattr(self, name).copy_(value)

    def encode(self, tokens: torch.Tensor, mask: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
        """(B, L, N, Ft), (B, L, N), (B, L, Fp) → (B, L, D) per-pair input of the LSTM."""
        parts = []
        if self.cfg.use_tokens:
            m = mask.unsqueeze(-1).to(tokens.dtype)
            h = self.token_mlp((tokens - self.token_mean) / self.token_std)
            count = m.sum(-2)
            mean = (h * m).sum(-2) / count.clamp_min(1.0)
            # ReLU outputs are >= 0, so masking with 0 keeps max over real tokens (0 when none).
            mx = (h * m).amax(-2)
            parts += [mean, mx, torch.log1p(count) / 6.0]
        if self.cfg.use_pair_columns:
            parts.append(self.pair_mlp((pairs - self.pair_mean) / self.pair_std))
        return torch.cat(parts, -1)

    def forward(
        self, tokens: torch.Tensor, mask: torch.Tensor, pairs: torch.Tensor, state: LSTMState | None = None
    ) -> tuple[torch.Tensor, LSTMState]:
        motion, state, _ = self.forward_with_ratio(tokens, mask, pairs, state)
        return motion, state

    def forward_with_ratio(
        self, tokens: torch.Tensor, mask: torch.Tensor, pairs: torch.Tensor, state: LSTMState | None = None
    ) -> tuple[torch.Tensor, LSTMState, torch.Tensor]:
        """:meth:`forward`, and the learned log ratio to the road-plane rule (B, L): what the
        step deviates from ``road_step_fused × height`` (the ground step column) by (0 where the rule is not used), for
        the training loss's penalty."""
        log_ratio = torch.zeros(pairs.shape[:-1], dtype=pairs.dtype, device=pairs.device)
        x = self.encode(tokens, mask, pairs)
        y, state = self.lstm(x, state)
        out = self.head(y)
        motion = out[..., :6] * self.target_std
        if self.cfg.geometry_prior and self.cfg.use_pair_columns:
            c = self.cfg
            rot = pairs[..., list(c.prior_rot_idx)]
            direction = pairs[..., list(c.prior_dir_idx)]
            step = nn.functional.softplus(out[..., 6:7]) * self.target_std[:3].norm()
            if c.ground_step_idx >= 0 and c.ground_count_idx >= 0:
                ground = pairs[..., c.ground_step_idx : c.ground_step_idx + 1]
                enough = pairs[..., c.ground_count_idx : c.ground_count_idx + 1] >= math.log1p(c.ground_min_count)
                # the ratio is bounded (×e^±ground_log_ratio_max) so a wild output cannot blow a step up,
                # and by the cue's own uncertainty where the config says so (see ground_ratio_sigmas)
                use_rule = enough & (ground > 0)
                bound = torch.full_like(ground, c.ground_log_ratio_max)
                if c.ground_sigma_idx >= 0 and c.ground_ratio_sigmas > 0:
                    sigma = pairs[..., c.ground_sigma_idx : c.ground_sigma_idx + 1]
                    bound = torch.minimum(bound, c.ground_ratio_sigmas * sigma)
                log_r = bound * torch.tanh(out[..., 6:7])
                step = torch.where(use_rule, ground * torch.exp(log_r), step)
                log_ratio = torch.where(use_rule, log_r, torch.zeros_like(log_r))[..., 0]
            if c.trust_geometry and c.rot_valid_idx >= 0 and c.dir_valid_idx >= 0:
                # A 0.05°-accurate essential-matrix rotation beats anything learned from a few
                # thousand pairs: keep it where valid and learn only scale and the flagged pairs.
                rot_ok = pairs[..., c.rot_valid_idx : c.rot_valid_idx + 1] > 0.5
                dir_ok = pairs[..., c.dir_valid_idx : c.dir_valid_idx + 1] > 0.5
                motion = torch.cat(
                    [
                        torch.where(dir_ok, direction * step, motion[..., :3] + direction * step),
                        torch.where(rot_ok, rot, motion[..., 3:] + rot),
                    ],
                    -1,
                )
            else:
                motion = motion + torch.cat([direction * step, rot], -1)
        return motion, state, log_ratio

    @torch.no_grad()
    def step(
        self, tokens: torch.Tensor, mask: torch.Tensor, pairs: torch.Tensor, state: LSTMState | None = None
    ) -> tuple[torch.Tensor, LSTMState]:
        """One pair: (N, Ft), (N,), (Fp,) → ((6,), state). What streaming inference calls."""
        motion, state = self.forward(tokens[None, None], mask[None, None], pairs[None, None], state)
        return motion[0, 0], state


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
