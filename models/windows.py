"""Sequences of sentences as tensors, cut into training windows.

A :class:`SequenceTensors` holds one sequence's pairs in order; a :class:`WindowDataset` cuts
sequences into windows of ``L`` consecutive pairs (the last window of a sequence is padded and
its padding marked invalid). Splits are by sequence, never by frame: a sequence belongs to
exactly one of train / val / test.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset


@dataclass
class SequenceTensors:
    """One sequence of P pairs.

    tokens: (P, N, Ft) float32 — up to N match tokens per pair, zero-padded
    mask:   (P, N) bool — True for real tokens (a pair may have none)
    pairs:  (P, Fp) float32 — the pair columns
    target: (P, 6) float32 relative motion ``[t, rotvec]`` (metres, radians), or None without ground truth
    heights: (P,) float64 camera height above the road (m) of each pair, or None (all 1). The network
        works in units of the camera height: it learns ``unit_target`` and its translation is
        multiplied by ``heights`` only at the end (``pairvo.models.train.predict_sequence``), so one model
        serves any mount.
    """

    name: str
    tokens: np.ndarray
    mask: np.ndarray
    pairs: np.ndarray
    target: np.ndarray | None = None
    scenario: str = ""
    split: str = ""
    timestamps: np.ndarray | None = None  # (P + 1,) frame times, when known
    meta: dict = field(default_factory=dict)
    heights: np.ndarray | None = None

    def __post_init__(self):
        P = len(self.pairs)
        if self.tokens.shape[0] != P or self.mask.shape != self.tokens.shape[:2]:
            raise ValueError(
                f"{self.name}: tokens {self.tokens.shape}, mask {self.mask.shape} and pairs {self.pairs.shape} disagree"
            )
        if self.target is not None and self.target.shape != (P, 6):
            raise ValueError(f"{self.name}: target must be ({P}, 6), got {self.target.shape}")
        if self.heights is not None and (self.heights.shape != (P,) or not (self.heights > 0).all()):
            raise ValueError(f"{self.name}: heights must be ({P},) and > 0")

    def height_scale(self) -> np.ndarray:
        """(P, 1) camera heights (m), ones when unknown."""
        return (np.ones(len(self)) if self.heights is None else self.heights)[:, None]

    def unit_target(self) -> np.ndarray | None:
        """(P, 6) float32 target with the translation in camera heights (what the network learns)."""
        if self.target is None:
            return None
        t = self.target.astype(np.float64)
        t[:, :3] /= self.height_scale()
        return t.astype(np.float32)

    def __len__(self) -> int:
        return len(self.pairs)


def normalization_stats(sequences: list[SequenceTensors]) -> dict[str, np.ndarray]:
    """Means and standard deviations from (training) sequences only.

    Token statistics use real tokens only; ``target_std`` is per component of the motion.
    """
    if not sequences:
        raise ValueError("no training sequences to compute normalisation statistics from")
    toks = np.concatenate([s.tokens[s.mask] for s in sequences])
    pairs = np.concatenate([s.pairs for s in sequences])
    with_target = [t for t in (s.unit_target() for s in sequences) if t is not None]  # None: no target
    target = np.concatenate(with_target) if with_target else np.ones((1, 6))
    tok_mean = toks.mean(0) if len(toks) else np.zeros(sequences[0].tokens.shape[-1])
    tok_std = toks.std(0) if len(toks) else np.ones(sequences[0].tokens.shape[-1])
    return {
        "token_mean": tok_mean,
        "token_std": tok_std,
        "pair_mean": pairs.mean(0),
        "pair_std": pairs.std(0),
        "target_std": np.sqrt((target**2).mean(0)),
    }


class WindowDataset(Dataset):
    """Windows of ``length`` consecutive pairs, starting every ``stride`` pairs.

    Items are dicts of tensors: tokens (L, N, Ft), mask (L, N), pairs (L, Fp), target (L, 6),
    valid (L,) — False on the padding after a sequence's last pair.
    """

    def __init__(self, sequences: list[SequenceTensors], length: int, stride: int | None = None):
        if length < 1:
            raise ValueError(f"window length must be >= 1, got {length}")
        self.sequences, self.length = sequences, length
        stride = stride or length
        self.index = [(si, start) for si, s in enumerate(sequences) for start in range(0, len(s), stride)]

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        si, start = self.index[i]
        s = self.sequences[si]
        end = min(start + self.length, len(s))
        n = end - start
        pad = self.length - n

        def take(a: np.ndarray, fill=0) -> torch.Tensor:
            part = a[start:end]
            if pad:
                part = np.concatenate([part, np.full((pad,) + part.shape[1:], fill, dtype=part.dtype)])
            return torch.from_numpy(np.ascontiguousarray(part))

        target = s.unit_target()
        if target is None:
            target = np.zeros((len(s), 6), np.float32)
        valid = np.zeros(self.length, dtype=bool)
        valid[:n] = True
        return {
            "tokens": take(s.tokens),
            "mask": take(s.mask, False),
            "pairs": take(s.pairs),
            "target": take(target),
            "valid": torch.from_numpy(valid),
        }


def window_loader(ds: WindowDataset, batch_size: int, shuffle: bool, seed: int) -> DataLoader:
    """A seeded, single-process loader: the same seed gives the same batches."""
    return DataLoader(
        ds, batch_size=batch_size, shuffle=shuffle, generator=torch.Generator().manual_seed(seed), num_workers=0
    )


class SentenceDataModule(L.LightningDataModule):
    """Training windows (overlapping by ``window − stride``) and validation windows (disjoint)
    over sequences loaded by :func:`pairvo.models.data.load_split`."""

    def __init__(
        self,
        train: list[SequenceTensors],
        val: list[SequenceTensors],
        window: int,
        stride: int,
        batch_size: int,
        seed: int = 0,
    ):
        super().__init__()
        self.train_seqs, self.val_seqs = train, val
        self.window, self.stride, self.batch_size, self.seed = window, stride, batch_size, seed

    def train_dataloader(self) -> DataLoader:
        return window_loader(WindowDataset(self.train_seqs, self.window, self.stride), self.batch_size, True, self.seed)

    def val_dataloader(self) -> DataLoader:
        return window_loader(WindowDataset(self.val_seqs, self.window, self.window), self.batch_size, False, self.seed)
