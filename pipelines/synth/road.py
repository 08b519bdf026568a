"""The road the scene is laid out along: the ground path under the camera and its lateral profile.

Coordinates: the world frame of the trajectory (KITTI axes, y down, gravity +y). The path
is the ground under the camera; ``s`` is arc length along it and ``d`` the signed lateral
offset (positive to the right of the direction of travel).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .config import Layout, SceneConfig

PATH_STEP = 1.0  # m between path samples
PATH_EXTEND = 250.0  # m of straight path added before the start and after the end


class ScenePath:
    """The ground path under the camera, resampled every metre and extended at both ends.

    ``s`` (M,), ``p`` (M, 3) ground points, ``t`` (M, 3) horizontal unit tangents,
    ``r`` (M, 3) horizontal unit right vectors. ``s`` = 0 at the first camera frame.

    The ground point of a pose is ``camera_height_m`` straight below it, or along ``normals`` (F, 3),
    the road's down normal under each pose, where the trajectory gives them (a road profile: grade
    changes and banking). Then the road's height is exact between samples (linear in ``s``, not the
    nearest sample's) and ``bank`` (F,) radians tilts it across (+: the right side lower).
    """

    def __init__(
        self,
        poses: np.ndarray,
        camera_height_m: float,
        normals: np.ndarray | None = None,
        bank: np.ndarray | None = None,
    ):
        centres = poses[:, :3, 3]
        if normals is None:
            ground = centres + np.array([0.0, camera_height_m, 0.0])
        else:
            ground = centres + camera_height_m * np.asarray(normals, dtype=np.float64)
        step = np.linalg.norm(np.diff(ground[:, [0, 2]], axis=0), axis=1)
        keep = np.concatenate([[True], step > 1e-6])
        ground = ground[keep]
        s_raw = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ground[:, [0, 2]], axis=0), axis=1))])
        # directions at the ends: from the camera's forward axis (also defined when standing still)
        f0 = poses[0, :3, 2].copy()
        f1 = poses[-1, :3, 2].copy()
        f0[1] = f1[1] = 0
        f0 /= np.linalg.norm(f0)
        f1 /= np.linalg.norm(f1)
        exact = normals is not None
        if s_raw[-1] > PATH_STEP:
            s_in = np.arange(0.0, s_raw[-1], PATH_STEP)
            if exact and s_raw[-1] - s_in[-1] > 1e-6:  # up to the last pose's road point, not a metre short
                s_in = np.append(s_in, s_raw[-1])
            mid = np.stack([np.interp(s_in, s_raw, ground[:, k]) for k in range(3)], 1)
        else:
            s_in, mid = np.zeros(1), ground[:1]
        if exact and len(s_raw) > 1:  # the road goes on at its end grades beyond the path (np.interp holds them)
            f0[1] = (ground[1, 1] - ground[0, 1]) / max(s_raw[1] - s_raw[0], 1e-9)
            f1[1] = (ground[-1, 1] - ground[-2, 1]) / max(s_raw[-1] - s_raw[-2], 1e-9)
        pre_s = np.arange(-PATH_EXTEND, 0.0, PATH_STEP)
        post_s = s_in[-1] + np.arange(PATH_STEP, PATH_EXTEND + PATH_STEP, PATH_STEP)
        pre = mid[0] + pre_s[:, None] * f0
        post = mid[-1] + (post_s - s_in[-1])[:, None] * f1
        self.s = np.concatenate([pre_s, s_in, post_s])
        self.p = np.concatenate([pre, mid, post])
        t = np.gradient(self.p[:, [0, 2]], axis=0)
        t /= np.linalg.norm(t, axis=1, keepdims=True) + 1e-12
        self.t = np.stack([t[:, 0], np.zeros(len(t)), t[:, 1]], 1)
        self.r = np.stack([self.t[:, 2], np.zeros(len(t)), -self.t[:, 0]], 1)
        self.tree = cKDTree(self.p[:, [0, 2]])
        self.length = float(s_in[-1])
        self.exact = exact
        #: cross-slope (M,) radians at the samples (None: a level road across)
        self.bank = None
        if bank is not None:
            bank = np.asarray(bank, dtype=np.float64)[keep]
            self.bank = np.interp(self.s, s_raw, bank) if len(s_raw) > 1 else np.full(len(self.s), bank[0])

    def bank_at(self, s: np.ndarray) -> np.ndarray:
        """Cross-slope (K,) radians at arc lengths ``s`` (zeros on a level road)."""
        s = np.atleast_1d(np.asarray(s, dtype=np.float64))
        return np.zeros(len(s)) if self.bank is None else np.interp(s, self.s, self.bank)

    def _surface_y(self, s: np.ndarray, d: np.ndarray) -> np.ndarray:
        """The exact road's height at path coordinates (s, d): linear in s, tilted by the bank across."""
        y = np.interp(s, self.s, self.p[:, 1])
        return y if self.bank is None else y + d * np.tan(self.bank_at(s))

    def nearest(self, xz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance (K,) and index (K,) of the nearest path sample to points ``xz`` (K, 2)."""
        return self.tree.query(xz)

    def frame_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ground point, tangent, right (each (K, 3)) at arc lengths ``s`` (K,), interpolated."""
        s = np.atleast_1d(np.asarray(s, dtype=np.float64))
        p = np.stack([np.interp(s, self.s, self.p[:, k]) for k in range(3)], 1)
        t = np.stack([np.interp(s, self.s, self.t[:, k]) for k in range(3)], 1)
        t /= np.linalg.norm(t, axis=1, keepdims=True) + 1e-12
        r = np.stack([t[:, 2], np.zeros(len(t)), -t[:, 0]], 1)
        return p, t, r

    def ground_height(self, xz: np.ndarray) -> np.ndarray:
        """Ground y (K,) at points ``xz`` (K, 2): the height of the nearest path sample (exact: of the road
        at the point's path coordinates)."""
        if self.exact:
            return self.sd(xz)[2]
        _, idx = self.nearest(xz)
        return self.p[idx, 1]

    def sd(self, xz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Path coordinates (s, d) and ground y of points ``xz`` (K, 2)."""
        _, idx = self.nearest(xz)
        rel = np.stack([xz[:, 0] - self.p[idx, 0], xz[:, 1] - self.p[idx, 2]], 1)
        s = self.s[idx] + (rel * self.t[idx][:, [0, 2]]).sum(1)
        d = (rel * self.r[idx][:, [0, 2]]).sum(1)
        return s, d, (self._surface_y(s, d) if self.exact else self.p[idx, 1])


@dataclass
class RoadProfile:
    """Lateral layout in path coordinates: asphalt between ``road_lo`` and ``road_hi`` (m)."""

    road_lo: float
    road_hi: float
    shoulder: float
    lane_width: float
    lanes_left: int
    lanes_right: int
    markings: bool

    @classmethod
    def from_config(cls, conf: SceneConfig) -> RoadProfile:
        lw = conf.lane_width
        return cls(
            -lw / 2 - conf.lanes_left * lw,
            lw / 2 + conf.lanes_right * lw,
            conf.shoulder,
            lw,
            conf.lanes_left,
            conf.lanes_right,
            conf.layout is Layout.ROAD,
        )

    @property
    def clear_lo(self) -> float:
        return self.road_lo - self.shoulder

    @property
    def clear_hi(self) -> float:
        return self.road_hi + self.shoulder


def clear_of_path(path: ScenePath, profile: RoadProfile, xz: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """True where a footprint of ``radius`` (K,) at ``xz`` (K, 2) keeps off the road and shoulders.

    Checked against the nearest path sample, so a tight turn or a path that comes back
    near itself cannot put an object on the road.
    """
    _, d, _ = path.sd(xz)
    return (d + radius <= profile.clear_lo) | (d - radius >= profile.clear_hi)
