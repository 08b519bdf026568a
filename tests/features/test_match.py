from __future__ import annotations

import cv2
import numpy as np
import pytest

from pairvo.features.match import MatchConfig, match_descriptors


def _float_sets(rng, n=400):
    d0 = rng.random((n, 128)).astype(np.float32)
    perm = rng.permutation(n)
    d1 = d0[perm] + rng.normal(0, 0.01, (n, 128)).astype(np.float32)
    return d0, d1, perm


def _binary_sets(rng, n=400):
    d0 = rng.integers(0, 256, (n, 32), dtype=np.uint8)
    perm = rng.permutation(n)
    flips = rng.random((n, 32 * 8)) < 0.02  # ≈ 5 of 256 bits differ
    d1 = np.bitwise_xor(d0[perm], np.packbits(flips, axis=1))
    return d0, d1, perm


@pytest.mark.parametrize("binary", [False, True])
def test_flann_recovers_a_known_permutation_with_ratios_and_distances(binary):
    rng = np.random.default_rng(0)
    d0, d1, perm = (_binary_sets if binary else _float_sets)(rng)
    cv2.setRNGSeed(3)
    m = match_descriptors(d0, d1, binary, MatchConfig())
    truth = np.empty_like(perm)
    truth[perm] = np.arange(len(perm))  # row i of d0 is row truth[i] of d1
    assert len(m) > 0.9 * len(d0)
    assert np.mean(m.idx1 == truth[m.idx0]) > 0.99
    assert (m.ratio < 0.8).all() and np.all(np.diff(m.ratio) >= 0)  # sorted by ratio
    norm = cv2.NORM_HAMMING if binary else cv2.NORM_L2
    exact = np.array([cv2.norm(d0[i], d1[j], norm) for i, j in zip(m.idx0[:20], m.idx1[:20])])
    assert np.allclose(m.distance[:20], exact, rtol=1e-4)
    assert len(np.unique(m.idx1)) == len(m)  # one match per keypoint of frame 1


def test_mutual_check_only_removes_and_matching_is_deterministic():
    rng = np.random.default_rng(1)
    d0, d1, _ = _float_sets(rng)
    d1 = np.concatenate([d1, rng.random((200, 128)).astype(np.float32)])
    cv2.setRNGSeed(5)
    a = match_descriptors(d0, d1, False, MatchConfig(mutual=False))
    cv2.setRNGSeed(5)
    b = match_descriptors(d0, d1, False, MatchConfig(mutual=True))
    cv2.setRNGSeed(5)
    again = match_descriptors(d0, d1, False, MatchConfig(mutual=False))
    assert set(zip(b.idx0, b.idx1)) <= set(zip(a.idx0, a.idx1))
    assert np.array_equal(a.idx0, again.idx0) and np.array_equal(a.idx1, again.idx1)
    assert len(match_descriptors(d0[:1], d1, False, MatchConfig())) == 0
