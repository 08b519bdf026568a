"""The options of :class:`pairvo.models.net.MotionNet`, checked when they are set: a dataclass with no torch
import, so a scenario config's ``net:`` section and ``train-lstm --net KEY=VALUE`` are checked when
they are read (:func:`pairvo.core.config.build`), before torch and Lightning are loaded."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Annotated

from pairvo.core.config import Range, check_ranges
from pairvo.core.errors import FieldError

#: a layer size or count (at least 1)
Size = Annotated[int, Range(ge=1)]
#: the options that are layer sizes or counts
SIZES = ("token_dim", "pair_dim", "token_hidden", "token_out", "pair_hidden", "lstm_hidden", "lstm_layers")
#: the options that are indices into the raw pair columns (-1: none)
COLUMN_INDICES = ("rot_valid_idx", "dir_valid_idx", "ground_step_idx", "ground_count_idx", "ground_sigma_idx")


@dataclass
class MotionNetConfig:
    token_dim: Size
    pair_dim: Size
    token_hidden: Size = 64
    token_out: Size = 96
    pair_hidden: Size = 48
    lstm_hidden: Size = 128
    lstm_layers: Size = 1
    dropout: Annotated[float, Range(ge=0, lt=1)] = 0.0
    use_tokens: bool = True
    use_pair_columns: bool = True
    geometry_prior: bool = True
    #: indices into the *raw* pair columns of the essential-matrix rotation vector and translation
    #: direction; the data stage writes zeros there when the geometry failed, which switches the prior off
    prior_rot_idx: tuple[int, int, int] = (0, 1, 2)
    prior_dir_idx: tuple[int, int, int] = (3, 4, 5)
    #: with ``trust_geometry``, where these raw 0/1 columns say the geometry is valid the output *is*
    #: the essential-matrix rotation (and direction × learned step); the learned corrections act only
    #: on flagged pairs. -1: no such column (corrections everywhere).
    rot_valid_idx: int = 6
    dir_valid_idx: int = 7
    trust_geometry: bool = True
    #: road-plane scale prior: where the road-plane cue has at least ``ground_min_count`` road inliers
    #: behind it, the step is that cue times a learned ratio (1 at the start: the model starts as the
    #: ``ground_plane`` rule) instead of a free output. -1: off. Raw pair columns: the smoothed
    #: road-plane step (camera heights; pairvo.features.road_plane) and log(1 + its road inliers).
    ground_step_idx: int = -1
    ground_count_idx: int = -1
    ground_min_count: Annotated[int, Range(ge=0)] = 4
    #: bound of the learned log ratio on the road-plane step (ratio in [e^-b, e^b])
    ground_log_ratio_max: Annotated[float, Range(gt=0)] = 1.0
    #: the cue's own log uncertainty (raw pair column: pairvo.features.carried_scale's fused sigma) and how
    #: many of it the learned ratio may move the step: |log ratio| <= min(ground_log_ratio_max,
    #: ground_ratio_sigmas × sigma). A correction the cue's reliability does not allow (a reliable
    #: road under the camera, read by a model on footage unlike its renders) cannot be learned.
    #: -1 / 0: no such bound.
    ground_sigma_idx: int = -1
    ground_ratio_sigmas: Annotated[float, Range(ge=0)] = 0.0

    def __post_init__(self) -> None:
        check_ranges(self)
        columns = f"a pair column index in 0..{self.pair_dim - 1}"
        for name in COLUMN_INDICES:
            if not -1 <= getattr(self, name) < self.pair_dim:
                raise FieldError(name, f"must be {columns}, or -1 for none, got {getattr(self, name)!r}")
        for name in ("prior_rot_idx", "prior_dir_idx"):
            value = tuple(getattr(self, name))  # a model's metadata (JSON) gives a list
            if not all(0 <= i < self.pair_dim for i in value):
                raise FieldError(name, f"must be three of {columns}, got {list(value)!r}")
            object.__setattr__(self, name, value)
        if not (self.use_tokens or self.use_pair_columns):
            raise FieldError("use_pair_columns", "and use_tokens are both false: the model needs one of them")

    def to_dict(self) -> dict:
        return asdict(self)
