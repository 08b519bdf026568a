"""The DeepVO family's input (:mod:`.deepvo`): normalised frames, and the windows of pairs it trains
and predicts on.

Frames are downscaled grayscale, normalised to [−0.5, 0.5] (an unreadable frame is mid grey), each
decoded once. Training windows start every ``stride`` pairs, the last ending at the last pair
(:func:`window_starts`); the bidirectional head's test-time windows (:func:`window_plan`) give each
pair to the one window whose centre is nearest to it.
"""

from __future__ import annotations

import numpy as np

from pairvo.core.errors import ConfigError

from .common import BaselineSequence, iter_frames
from .deepvo_config import DeepVOConfig


def normalise_frame(img: np.ndarray | None, size: tuple[int, int]) -> np.ndarray:
    """Resized uint8 (h, w) → float32 in [−0.5, 0.5]; an unreadable frame (None) becomes all 0 (mid grey)."""
    if img is None:
        return np.zeros((size[1], size[0]), np.float32)
    return img.astype(np.float32) / 255.0 - 0.5


def sequence_frames(seq: BaselineSequence, cfg: DeepVOConfig) -> np.ndarray:
    """(P+1, h, w) float32 frames of a sequence, each decoded once."""
    size = (cfg.width, cfg.height)
    return np.stack([normalise_frame(im, size) for im in iter_frames(seq, size)])


def window_starts(n_pairs: int, length: int, stride: int) -> list[int]:
    """Starts of windows of ``length`` pairs every ``stride`` pairs, plus one ending at the last pair
    when the stride does not land there (a single window at 0 for a sequence of at most ``length``)."""
    return list(range(0, max(n_pairs - length, 0) + 1, stride)) + (
        [n_pairs - length] if n_pairs > length and (n_pairs - length) % stride else []
    )


def window_plan(n_pairs: int, length: int, stride: int | None = None) -> tuple[list[int], np.ndarray, int]:
    """The bidirectional head's test-time windows: ``(starts, owner, length)``.

    Windows of ``length`` pairs (shortened to ``n_pairs`` for a shorter sequence) start every
    ``stride`` pairs (default ``length // 2``, at least 1, at most ``length``), the last ending at
    the last pair; ``owner[i]`` is the window pair ``i`` is taken from: the one whose centre is
    nearest (ties: the earlier), which always contains it. Every pair has exactly one owner.
    """
    if n_pairs <= 0:
        return [], np.zeros(0, int), 0
    length = min(int(length), n_pairs)
    stride = max(1, length // 2) if stride is None else int(stride)
    if not 1 <= stride <= length:
        raise ConfigError(f"prediction stride must be in [1, window={length}], got {stride}")
    starts = window_starts(n_pairs, length, stride)
    centres = np.asarray(starts, np.float64) + (length - 1) / 2
    i = np.arange(n_pairs)
    right = np.clip(np.searchsorted(centres, i), 0, len(starts) - 1)
    left = np.clip(right - 1, 0, len(starts) - 1)
    owner = np.where(np.abs(i - centres[left]) <= np.abs(centres[right] - i), left, right)
    return starts, owner, length
