"""Small numpy two-view scenes with known truth, for testing and benchmarking PSC-RANSAC.

Static 3-D points seen by two cameras with a known relative pose, plus rigid groups of points
that move on their own (independently moving objects) and a fraction of false matches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pairvo.core.geometry import rotvec_to_matrix

#: KITTI-like camera (fx = fy = 707 px, 1241 × 376).
KITTI_K = np.array([[707.0912, 0.0, 601.8873], [0.0, 707.0912, 183.1104], [0.0, 0.0, 1.0]])
KITTI_SIZE = (1241, 376)


@dataclass
class TwoViewScene:
    """u0, u1 (N, 2) pixel matches; ``static`` (N,) bool (true static world point, correct match);
    ``kind`` (N,) int8: 0 static, 1 moving object, 2 false match; R, t: X1 = R X0 + t (t in
    metres); K (3, 3)."""

    u0: np.ndarray
    u1: np.ndarray
    static: np.ndarray
    kind: np.ndarray
    R: np.ndarray
    t: np.ndarray
    K: np.ndarray


def _project(K: np.ndarray, X: np.ndarray) -> np.ndarray:
    p = X @ K.T
    return p[:, :2] / p[:, 2:]


def make_scene(
    seed: int = 0,
    n_static: int = 400,
    n_objects: int = 2,
    object_points: int = 40,
    object_speed: float = 0.5,
    false_fraction: float = 0.05,
    noise_px: float = 0.5,
    forward: float = 1.0,
    yaw_deg: float = 1.0,
    K: np.ndarray = KITTI_K,
    size: tuple[int, int] = KITTI_SIZE,
) -> TwoViewScene:
    """A forward-driving pair: camera 1 is ``forward`` m ahead of camera 0 and yawed by ``yaw_deg``.

    Each object is a 2 × 1.5 × 4 m box of points 8–25 m ahead that translates by
    ``object_speed`` m in a random direction, mostly along the road (so that many of its
    matches are close to their epipolar lines and survive plain RANSAC)."""
    rng = np.random.default_rng(seed)
    w, h = size
    # camera 1 pose in camera 0: C1 = (small lateral, 0, forward); R_wc1 = yaw
    R_01 = rotvec_to_matrix(np.array([0.0, np.radians(yaw_deg), 0.0]))
    c1 = np.array([0.02 * forward, 0.0, forward])
    R = R_01.T  # X1 = R (X0 − c1)
    t = -R @ c1

    def visible(X0, X1):
        ok = (X0[:, 2] > 1.0) & (X1[:, 2] > 1.0)
        p0, p1 = _project(K, X0), _project(K, X1)
        ok &= (p0[:, 0] >= 0) & (p0[:, 0] < w) & (p0[:, 1] >= 0) & (p0[:, 1] < h)
        ok &= (p1[:, 0] >= 0) & (p1[:, 0] < w) & (p1[:, 1] >= 0) & (p1[:, 1] < h)
        return ok, p0, p1

    u0s, u1s, kinds = [], [], []
    got = 0
    while got < n_static:  # static world: points on a corridor (ground, walls) up to 60 m
        m = 4 * n_static
        depth = rng.uniform(4.0, 60.0, m)
        x = rng.uniform(-12, 12, m)
        y = np.where(rng.random(m) < 0.4, 1.65, rng.uniform(-4, 1.65, m))
        X0 = np.stack([x, y, depth], 1)
        ok, p0, p1 = visible(X0, X0 @ R.T + t)
        k = min(int(ok.sum()), n_static - got)
        u0s.append(p0[ok][:k])
        u1s.append(p1[ok][:k])
        kinds.append(np.zeros(k, np.int8))
        got += k
    for _ in range(n_objects):
        centre = np.array([rng.uniform(-5, 5), 0.5, rng.uniform(8, 25)])
        pts = centre + rng.uniform([-1, -0.75, -2], [1, 0.75, 2], (object_points * 3, 3))
        heading = np.radians(rng.uniform(-20, 20))
        v = object_speed * np.array([np.sin(heading), 0.0, np.cos(heading)]) * rng.choice([-1.0, 1.0])
        ok, p0, p1 = visible(pts, (pts + v) @ R.T + t)
        k = min(int(ok.sum()), object_points)
        u0s.append(p0[ok][:k])
        u1s.append(p1[ok][:k])
        kinds.append(np.ones(k, np.int8))
    u0, u1 = np.concatenate(u0s), np.concatenate(u1s)
    kind = np.concatenate(kinds)
    n_false = int(round(false_fraction * len(u0)))
    if n_false:
        fi = rng.choice(len(u0), n_false, replace=False)
        u1[fi] = np.stack([rng.uniform(0, w, n_false), rng.uniform(0, h, n_false)], 1)
        kind[fi] = 2
    u0 = u0 + rng.normal(0, noise_px, u0.shape)
    u1 = u1 + rng.normal(0, noise_px, u1.shape)
    perm = rng.permutation(len(u0))
    return TwoViewScene(u0[perm], u1[perm], kind[perm] == 0, kind[perm], R, t, K)
