"""FLANN matching: randomized k-d forest for float descriptors, LSH for binary ones, Lowe's ratio
test and an optional mutual (cross) check.

FLANN's randomized trees draw from OpenCV's RNG; callers that need reproducible matches call
``cv2.setRNGSeed`` before :func:`match_descriptors` (``pairvo.features.pair.match_pair`` does, per pair).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import cv2
import numpy as np

from pairvo.core.config import Range, check_ranges

#: FLANN index algorithm ids (cv2.flann has no Python enum for them).
FLANN_INDEX_KDTREE = 1
FLANN_INDEX_LSH = 6


@dataclass(frozen=True)
class MatchConfig:
    """Matching parameters (one preset section ``match:``)."""

    #: Lowe's ratio test: keep when d1 < ratio * d2 (Lowe 2004 uses 0.8)
    ratio: Annotated[float, Range(gt=0, le=1)] = 0.8
    mutual: bool = False  # also require the match to be the best in the reverse direction
    kd_trees: Annotated[int, Range(ge=1)] = 4  # randomized k-d trees (float descriptors)
    checks: Annotated[int, Range(ge=1)] = 32  # leaves visited per query; more is slower and closer to exact
    lsh_tables: Annotated[int, Range(ge=1)] = 6  # LSH hash tables (binary descriptors)
    lsh_key_size: int = 12  # LSH key bits
    lsh_probe: int = 1  # LSH multi-probe level

    def __post_init__(self):
        check_ranges(self)


@dataclass
class Matches:
    """Putative matches (M of them): ``idx0``/``idx1`` (M,) int32 into the two keypoint sets,
    ``distance`` (M,) float32 descriptor distance, ``ratio`` (M,) float32 = d1 / d2 (1 when the
    second neighbour is missing). Sorted by ratio, then distance, then idx0."""

    idx0: np.ndarray
    idx1: np.ndarray
    distance: np.ndarray
    ratio: np.ndarray

    def __len__(self) -> int:
        return len(self.idx0)

    @classmethod
    def empty(cls) -> Matches:
        return cls(np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0, np.float32), np.zeros(0, np.float32))


def _index_params(binary: bool, conf: MatchConfig) -> dict:
    if binary:
        return dict(
            algorithm=FLANN_INDEX_LSH,
            table_number=conf.lsh_tables,
            key_size=conf.lsh_key_size,
            multi_probe_level=conf.lsh_probe,
        )
    return dict(algorithm=FLANN_INDEX_KDTREE, trees=conf.kd_trees)


def _knn(q: np.ndarray, t: np.ndarray, binary: bool, conf: MatchConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """k=2 neighbours of each query row (Q, D) among the train rows t: train idx (Q,) int32,
    d1, d2 (Q,) float32 (−1 / inf where missing). A ``cv2.flann.Index`` answers in arrays (the
    same neighbours as ``FlannBasedMatcher.knnMatch``, without one DMatch object per match)."""
    n = len(q)
    idx, dist = cv2.flann.Index(t, _index_params(binary, conf)).knnSearch(q, 2, params=dict(checks=conf.checks))
    idx = np.asarray(idx, np.int64).reshape(n, 2)
    dist = np.asarray(dist, np.float64).reshape(n, 2)
    if not binary:
        dist = np.sqrt(np.maximum(dist, 0.0))  # the k-d index returns squared L2 distances
    dist = np.where(idx >= 0, dist, np.inf)
    return (
        np.where(idx[:, 0] >= 0, idx[:, 0], -1).astype(np.int32),
        dist[:, 0].astype(np.float32),
        dist[:, 1].astype(np.float32),
    )


def match_descriptors(desc0: np.ndarray, desc1: np.ndarray, binary: bool, conf: MatchConfig) -> Matches:
    """Match (N0, D) against (N1, D) descriptors: ratio test, then the optional mutual check.

    Binary descriptors must be uint8 (Hamming), float ones float32 (L2)."""
    if len(desc0) < 2 or len(desc1) < 2:
        return Matches.empty()
    idx1, d1, d2 = _knn(desc0, desc1, binary, conf)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(np.isfinite(d2) & (d2 > 0), d1 / d2, np.where(d1 == 0, 0.0, 1.0)).astype(np.float32)
    keep = (idx1 >= 0) & (ratio < conf.ratio)
    if conf.mutual:
        back, _, _ = _knn(desc1, desc0, binary, conf)
        ok = np.zeros_like(keep)
        ok[keep] = back[idx1[keep]] == np.nonzero(keep)[0]
        keep &= ok
    i0 = np.nonzero(keep)[0].astype(np.int32)
    i1, dist, r = idx1[keep], d1[keep], ratio[keep]
    # one keypoint of frame 1 may be claimed twice: keep its best-ratio match only
    order = np.lexsort((i0, dist, r))
    i0, i1, dist, r = i0[order], i1[order], dist[order], r[order]
    _, first = np.unique(i1, return_index=True)
    first.sort()
    return Matches(i0[first], i1[first].astype(np.int32), dist[first].astype(np.float32), r[first])
