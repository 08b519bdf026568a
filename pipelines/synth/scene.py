"""Scene building along a camera trajectory: ground, roadside structure and moving objects.

The scene is generated lazily, piece by piece, as the camera approaches: ground *tiles*
(a height field on a square grid) and static *chunks* (the objects along 40 m of path).
Each piece depends only on the scene seed, its key and the path, so memory stays bounded
however long the sequence is, and the bytes do not depend on the order pieces are built in.

Coordinates: the world frame of the trajectory (KITTI axes, y down, gravity +y). The path
is the ground under the camera; ``s`` is arc length along it and ``d`` the signed lateral
offset (positive to the right of the direction of travel).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .config import Layout, SceneConfig
from .meshes import (VERTEX_FLOATS, blob, box, car_mesh, cyclist_mesh, pedestrian_mesh, prism, yaw_matrix)
from .textures import TILE_METRES, Material

PATH_STEP = 1.0     # m between path samples
PATH_EXTEND = 250.0  # m of straight path added before the start and after the end


class ScenePath:
    """The ground path under the camera, resampled every metre and extended at both ends.

    ``s`` (M,), ``p`` (M, 3) ground points, ``t`` (M, 3) horizontal unit tangents,
    ``r`` (M, 3) horizontal unit right vectors. ``s`` = 0 at the first camera frame.
    """

    def __init__(self, poses: np.ndarray, camera_height: float):
        centres = poses[:, :3, 3]
        ground = centres + np.array([0.0, camera_height, 0.0])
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
        if s_raw[-1] > PATH_STEP:
            s_in = np.arange(0.0, s_raw[-1], PATH_STEP)
            mid = np.stack([np.interp(s_in, s_raw, ground[:, k]) for k in range(3)], 1)
        else:
            s_in, mid = np.zeros(1), ground[:1]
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
        """Ground y (K,) at points ``xz`` (K, 2): the height of the nearest path sample."""
        _, idx = self.nearest(xz)
        return self.p[idx, 1]

    def sd(self, xz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Path coordinates (s, d) and ground y of points ``xz`` (K, 2)."""
        _, idx = self.nearest(xz)
        rel = np.stack([xz[:, 0] - self.p[idx, 0], xz[:, 1] - self.p[idx, 2]], 1)
        s = self.s[idx] + (rel * self.t[idx][:, [0, 2]]).sum(1)
        d = (rel * self.r[idx][:, [0, 2]]).sum(1)
        return s, d, self.p[idx, 1]


@dataclass
class Piece:
    """A lazily built part of the static scene: vertices (N, 12) relative to ``origin`` (3,).

    The vertices are the concatenation of P objects; object k is vertices
    ``first[k] : first[k] + count[k]`` inside the sphere ``centre[k]`` (3, relative to
    ``origin``), ``radius[k]``, so the renderer can cull objects outside the view one by one.
    """

    key: tuple
    origin: np.ndarray
    vertices: np.ndarray
    first: np.ndarray   # (P,) int
    count: np.ndarray   # (P,) int
    centre: np.ndarray  # (P, 3)
    radius: np.ndarray  # (P,)

    @classmethod
    def from_parts(cls, key: tuple, origin: np.ndarray, parts: list[np.ndarray]) -> "Piece":
        """A piece from object meshes ``parts`` (each (n_k, 12), relative to ``origin``)."""
        parts = [p for p in parts if len(p)]
        count = np.array([len(p) for p in parts], dtype=np.int64)
        first = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64) if len(parts) else count
        lo = np.array([p[:, 0:3].min(0) for p in parts]).reshape(-1, 3)
        hi = np.array([p[:, 0:3].max(0) for p in parts]).reshape(-1, 3)
        centre = (lo + hi) / 2
        radius = np.array([np.linalg.norm(p[:, 0:3] - c, axis=1).max() for p, c in zip(parts, centre)])
        verts = np.concatenate(parts) if parts else np.zeros((0, VERTEX_FLOATS), np.float32)
        return cls(key, origin, verts, first, count, centre, radius.reshape(-1))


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
    def from_config(cls, conf: SceneConfig) -> "RoadProfile":
        lw = conf.lane_width
        return cls(-lw / 2 - conf.lanes_left * lw, lw / 2 + conf.lanes_right * lw, conf.shoulder, lw,
                   conf.lanes_left, conf.lanes_right, conf.layout is Layout.ROAD)

    @property
    def clear_lo(self) -> float:
        return self.road_lo - self.shoulder

    @property
    def clear_hi(self) -> float:
        return self.road_hi + self.shoulder


@dataclass
class MovingObject:
    """An independently moving object driven along the path: ``s(t) = s0 + speed·t`` at offset ``d``."""

    oid: int
    kind: str         # car | pedestrian | cyclist
    s0: float
    speed: float      # m/s along the path; negative = against the camera's direction
    d: float
    tone: float       # albedo multiplier (paint colour in gray)

    def pose(self, path: ScenePath, t: float) -> np.ndarray | None:
        """World pose (4, 4) at time ``t`` s, or None once the object is off the path."""
        objs, T = moving_poses([self], path, t)
        return T[0] if objs else None


def moving_poses(objects: list[MovingObject], path: ScenePath, t: float) -> tuple[list[MovingObject], np.ndarray]:
    """World poses of all ``objects`` at time ``t`` in one vectorised pass (what
    :meth:`MovingObject.pose` gives one by one): the objects still on the path and their (K, 4, 4) poses."""
    if not objects:
        return [], np.zeros((0, 4, 4))
    s = np.array([o.s0 + o.speed * t for o in objects])
    on = (s >= path.s[0] + 5) & (s <= path.s[-1] - 5)
    objs = [o for o, k in zip(objects, on) if k]
    if not objs:
        return [], np.zeros((0, 4, 4))
    p, tan, right = path.frame_at(s[on])
    d = np.array([o.d for o in objs])
    pos = p + d[:, None] * right
    pos[:, 1] = path.ground_height(pos[:, [0, 2]])
    sign = np.where(np.array([o.speed for o in objs]) >= 0, 1.0, -1.0)
    fwd = tan * sign[:, None]
    yaw = np.arctan2(fwd[:, 0], fwd[:, 2])
    c, sn = np.cos(yaw), np.sin(yaw)
    T = np.zeros((len(objs), 4, 4))
    T[:, 0, 0], T[:, 0, 2], T[:, 1, 1], T[:, 2, 0], T[:, 2, 2] = c, sn, 1.0, -sn, c  # yaw_matrix, batched
    T[:, :3, 3] = pos
    T[:, 3, 3] = 1.0
    return objs, T


MESHES = {"car": car_mesh, "pedestrian": pedestrian_mesh, "cyclist": cyclist_mesh}


class Scene:
    """Everything static and moving in one synthetic sequence."""

    def __init__(self, poses: np.ndarray, conf: SceneConfig, camera_height: float, seed: int, fps: float,
                 lamp_spacing: float = 0.0, lamp_height: float = 6.0):
        self.conf = conf
        self.lamp_spacing, self.lamp_height = float(lamp_spacing), float(lamp_height)
        self.seed = int(seed)
        self.path = ScenePath(poses, camera_height)
        self.profile = RoadProfile.from_config(conf)
        self.duration = (len(poses) - 1) / fps
        self.moving = self._make_moving() if conf.moving_objects else []
        self._lamps = self._make_lamps()

    # ---------- static pieces
    def tile_keys_near(self, centre: np.ndarray, radius: float) -> list[tuple]:
        ts = self.conf.tile_size
        i0, i1 = int(np.floor((centre[0] - radius) / ts)), int(np.floor((centre[0] + radius) / ts))
        j0, j1 = int(np.floor((centre[2] - radius) / ts)), int(np.floor((centre[2] + radius) / ts))
        ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
        cx, cz = (ii.ravel() + 0.5) * ts, (jj.ravel() + 0.5) * ts
        near = np.hypot(cx - centre[0], cz - centre[2]) <= radius + ts * 0.71
        dist, _ = self.path.nearest(np.stack([cx, cz], 1))
        ok = near & (dist <= self.conf.ground_extent + ts * 0.71)
        return [("tile", int(i), int(j)) for i, j in zip(ii.ravel()[ok], jj.ravel()[ok])]

    def chunk_keys_near(self, centre: np.ndarray, radius: float) -> list[tuple]:
        L = self.conf.chunk_length
        n0 = int(np.floor(self.path.s[0] / L))
        n1 = int(np.floor(self.path.s[-1] / L))
        mids = (np.arange(n0, n1 + 1) + 0.5) * L
        p, _, _ = self.path.frame_at(mids)
        reach = radius + L + self.conf.far_distance[1]
        ok = np.hypot(p[:, 0] - centre[0], p[:, 2] - centre[2]) <= reach
        return [("chunk", int(c)) for c in np.arange(n0, n1 + 1)[ok]]

    def build(self, key: tuple) -> Piece:
        return self._build_tile(key[1], key[2]) if key[0] == "tile" else self._build_chunk(key[1])

    def _build_tile(self, i: int, j: int) -> Piece:
        ts, st = self.conf.tile_size, self.conf.tile_step
        n = int(round(ts / st))
        x = i * ts + np.arange(n + 1) * st
        z = j * ts + np.arange(n + 1) * st
        X, Z = np.meshgrid(x, z, indexing="ij")
        xz = np.stack([X.ravel(), Z.ravel()], 1)
        s, d, y = self.path.sd(xz)
        origin = np.array([i * ts, float(np.median(y)), j * ts])
        pos = np.stack([xz[:, 0], y, xz[:, 1]], 1) - origin
        Y = y.reshape(n + 1, n + 1)
        gx, gz = np.gradient(Y, st, st)
        nrm = np.stack([gx.ravel(), -np.ones(len(xz)), gz.ravel()], 1)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        v = np.zeros(((n + 1) ** 2, VERTEX_FLOATS), np.float32)
        v[:, 0:3], v[:, 3:6] = pos, nrm
        v[:, 6], v[:, 7] = s, d
        v[:, 8:10] = xz  # world xz in metres; the shader divides by each ground material's tile size
        v[:, 10] = -1.0  # ground: material chosen per fragment from (s, d)
        a = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
        tri = np.stack([a, a + 1, a + n + 2, a, a + n + 2, a + n + 1], 1).ravel()
        return Piece.from_parts(("tile", i, j), origin, [v[tri]])

    def _clear_of_path(self, xz: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """True where a footprint of ``radius`` (K,) at ``xz`` (K, 2) keeps off the road and shoulders.

        Checked against the nearest path sample, so a tight turn or a path that comes back
        near itself cannot put an object on the road.
        """
        _, d, _ = self.path.sd(xz)
        return (d + radius <= self.profile.clear_lo) | (d - radius >= self.profile.clear_hi)

    def _build_chunk(self, c: int) -> Piece:
        conf, prof = self.conf, self.profile
        rng = np.random.default_rng([self.seed, 11, c + 1_000_000])
        uv_rng = np.random.default_rng([self.seed, 13, c + 1_000_000])  # own stream: placement stays as it was
        L = conf.chunk_length
        p_mid, _, _ = self.path.frame_at(np.array([(c + 0.5) * L]))
        origin = p_mid[0].copy()
        parts: list[np.ndarray] = []

        def place(count_per_100m, setback_range, radius_fn, make, min_side=None):
            n = rng.poisson(count_per_100m * L / 100.0 * 2)
            for _ in range(n):
                s = rng.uniform(c * L, (c + 1) * L)
                side = rng.choice([-1, 1]) if min_side is None else min_side
                rad = radius_fn()
                edge = prof.clear_hi if side > 0 else -prof.clear_lo
                off = edge + rad + rng.uniform(*setback_range)
                p, t, r = self.path.frame_at(np.array([s]))
                pos = p[0] + side * off * r[0]
                if not self._clear_of_path(pos[None, [0, 2]], np.array([rad]))[0]:
                    continue
                pos[1] = self.path.ground_height(pos[None, [0, 2]])[0]
                yaw = np.arctan2(t[0, 0], t[0, 2])
                parts.append(shift_uv(make(pos - origin, yaw, side, rad), uv_rng))

        def building(base, yaw, side, rad):
            w = rng.uniform(*conf.building_size)
            l = rng.uniform(*conf.building_size)
            h = rng.uniform(*conf.building_height)
            wall = [Material.FACADE, Material.BRICK, Material.CONCRETE][int(rng.integers(3))]
            R = yaw_matrix(yaw + rng.normal(0, 0.05))
            return box(base + [0, 0.3, 0], (w, h + 0.3, l), R, wall, face_materials={4: Material.ROOF})

        def tree(base, yaw, side, rad):
            h = rng.uniform(*conf.tree_height)
            trunk_h = h * rng.uniform(0.35, 0.5)
            r_trunk = rng.uniform(0.15, 0.3)
            out = [prism(base + [0, 0.2, 0], r_trunk, trunk_h + 0.2, 7, Material.BARK, top=False)]
            crown = h - trunk_h
            for _ in range(int(rng.integers(2, 5))):
                off = rng.normal(0, crown * 0.15, 3)
                cen = base + np.array([off[0], -trunk_h - crown * rng.uniform(0.35, 0.6), off[2]])
                rr = crown * rng.uniform(0.35, 0.55) * np.array([1, rng.uniform(0.8, 1.1), 1])
                out.append(blob(cen, rr, Material.FOLIAGE, rng))
            return np.concatenate(out)

        def pole(base, yaw, side, rad):
            h = rng.uniform(5.0, 8.0)
            return prism(base + [0, 0.2, 0], 0.09, h + 0.2, 6, Material.METAL)

        def sign(base, yaw, side, rad):
            R = yaw_matrix(yaw + np.pi + rng.normal(0, 0.2))
            h = rng.uniform(2.0, 3.0)
            return np.concatenate([prism(base + [0, 0.2, 0], 0.05, h + 0.2, 6, Material.METAL),
                                   box(base + [0, -h + 0.3, -0.08], (rng.uniform(0.7, 1.4), rng.uniform(0.6, 1.0),
                                                                      0.05), R, Material.SIGN, unit_uv=True)])

        def wall(base, yaw, side, rad):
            layout_park = conf.layout is Layout.PARK
            mat = Material.HEDGE if layout_park else Material.BRICK
            h = rng.uniform(0.8, 1.6) if layout_park else rng.uniform(1.0, 2.5)
            return box(base + [0, 0.2, 0], (0.5, h + 0.2, rng.uniform(6, 14)), yaw_matrix(yaw), mat)

        def delineator(base, yaw, side, rad):
            h = rng.uniform(0.9, 1.1)
            R = yaw_matrix(yaw)
            return np.concatenate([box(base + [0, 0.1, 0], (0.12, h + 0.1, 0.12), R, Material.WHITE),
                                   box(base + [0, -h + 0.35, 0], (0.13, 0.18, 0.13), R, Material.ASPHALT)])

        def fence(base, yaw, side, rad):
            n_posts = int(rng.integers(4, 12))
            gap = rng.uniform(2.0, 3.0)
            h = rng.uniform(0.9, 1.4)
            R = yaw_matrix(yaw)
            along = R @ np.array([0.0, 0.0, 1.0])
            mat = Material.BARK if rng.random() < 0.6 else Material.METAL
            out = [box(base + along * (k - (n_posts - 1) / 2) * gap + [0, 0.2, 0], (0.12, h + 0.2, 0.12), R, mat)
                   for k in range(n_posts)]
            length = (n_posts - 1) * gap
            for y in (h * 0.45, h * 0.9):
                out.append(box(base + [0, -y + 0.05, 0], (0.05, 0.1, length), R, mat))
            return np.concatenate(out)

        def bush(base, yaw, side, rad):
            mat = Material.HEDGE if rng.random() < 0.5 else Material.FOLIAGE
            out = []
            for _ in range(int(rng.integers(1, 4))):
                r = rng.uniform(*conf.bush_size) / 2
                off = rng.normal(0, r * 0.6, 3)
                cen = base + np.array([off[0], -r * rng.uniform(0.5, 0.8), off[2]])
                out.append(blob(cen, r * np.array([1.0, rng.uniform(0.6, 0.9), rng.uniform(0.8, 1.3)]), mat, rng))
            return np.concatenate(out)

        def far(base, yaw, side, rad):
            w = rng.uniform(30, 80)
            h = rng.uniform(8, 30)
            if rng.random() < 0.5:
                return blob(base + [0, -h * 0.3, 0], np.array([w / 2, h, w / 3]), Material.HILL, rng, 0.25)
            out = []
            for k in range(int(rng.integers(4, 9))):
                cen = base + np.array([rng.uniform(-w / 2, w / 2), -rng.uniform(4, 9), rng.uniform(-6, 6)])
                out.append(blob(cen, rng.uniform(3, 6, 3), Material.FOLIAGE, rng))
            return np.concatenate(out)

        place(conf.buildings_per_100m, conf.building_setback, lambda: conf.building_size[1] * 0.6, building)
        place(conf.trees_per_100m, conf.tree_setback, lambda: 1.5, tree)
        place(conf.poles_per_100m, (0.3, 1.0), lambda: 0.2, pole)
        place(conf.signs_per_100m, (0.3, 1.0), lambda: 0.8, sign)
        place(conf.walls_per_100m, (1.0, 8.0), lambda: 7.0, wall)
        place(conf.far_features_per_100m, conf.far_distance, lambda: 30.0, far)
        place(conf.delineators_per_100m, (0.2, 0.6), lambda: 0.15, delineator)
        place(conf.fences_per_100m, conf.fence_setback, lambda: 0.5, fence)
        place(conf.bushes_per_100m, conf.bush_setback, lambda: conf.bush_size[1], bush)
        parts.extend(self._roadside(c, origin, uv_rng))
        for lamp in self._lamps_in_chunk(c):
            parts.append(prism(lamp + [0, self.lamp_height, 0] - origin, 0.1, self.lamp_height, 6,
                               Material.METAL, top=False))
            parts.append(box(lamp - origin + [0, 0.05, 0], (0.5, 0.25, 0.8), np.eye(3), Material.WHITE, emit=1.0))
        return Piece.from_parts(("chunk", c), origin, parts)

    # ---------- close roadside clutter: parked cars, kerbs, low walls and hedges along the road edge
    def _roadside(self, c: int, origin: np.ndarray, uv_rng: np.random.Generator) -> list[np.ndarray]:
        """The objects of chunk ``c`` that line the road edge (vertices relative to ``origin``).

        Parked cars stand in rows along the road edge (``parked_car_offset`` beyond it, never over a
        driven lane or a pedestrians' walk line); a kerb (``kerb_height``) runs along the outer shoulder
        edges; low walls and hedges run along the verge ``roadside_setback`` beyond the kerb. Runs follow
        the path's curves and grade. An own random stream, so the other objects do not move with these.
        """
        conf, prof = self.conf, self.profile
        rng = np.random.default_rng([self.seed, 17, c + 1_000_000])
        L = conf.chunk_length
        parts: list[np.ndarray] = []
        lw = prof.lane_width
        # parked cars: their footprint keeps off the driven lanes (the ego lane and everything left of it)
        walks = []
        if conf.layout is Layout.ROAD and conf.pedestrians_per_km > 0:
            walks = [prof.road_hi + prof.shoulder / 2, prof.road_lo - prof.shoulder / 2]
        lo, hi = int(conf.parked_car_row[0]), int(conf.parked_car_row[1])
        mesh = car_mesh(emit_front=0.0, emit_back=0.0)
        half_w, half_l = 0.92, 2.18  # the car mesh's footprint, lamps included
        for side in ((1,) if int(conf.parked_car_sides) == 1 else (1, -1)):
            for _ in range(rng.poisson(conf.parked_cars_per_100m * L / 100.0 / ((lo + hi) / 2))):
                s0 = rng.uniform(c * L, (c + 1) * L)
                k = int(rng.integers(lo, hi + 1))
                off = rng.uniform(*conf.parked_car_offset)
                s_cars = s0 + np.concatenate([[0.0], np.cumsum(rng.uniform(5.0, 6.5, k - 1))])
                jitter = rng.normal(0.0, 0.08, k)
                flips = rng.random(k) < 0.15
                yaw_jitter = rng.normal(0.0, 0.03, k)
                edge = prof.road_hi if side > 0 else prof.road_lo
                for s, dj, flip, yj in zip(s_cars, jitter, flips, yaw_jitter):
                    d = edge + side * (off + dj)
                    if any(abs(w - d) < half_w + 0.3 for w in walks):
                        continue
                    p, t, r = self.path.frame_at(np.array([s]))
                    pos = p[0] + d * r[0]
                    # right-hand traffic: cars along the left kerb face the oncoming direction
                    yaw = np.arctan2(t[0, 0], t[0, 2]) + (np.pi if side < 0 else 0.0) + (np.pi if flip else 0.0) + yj
                    R = yaw_matrix(yaw)
                    corners = pos + np.array([[a * half_w, 0.0, b * half_l] for a in (-1, 1) for b in (-1, 1)]) @ R.T
                    _, dc, _ = self.path.sd(corners[:, [0, 2]])
                    if not ((dc >= lw / 2).all() if side > 0 else (dc <= prof.road_lo).all()):
                        continue
                    if conf.kerb_height > 0 and not ((dc <= prof.clear_hi).all() and (dc >= prof.clear_lo).all()):
                        continue
                    pos[1] = self.path.ground_height(pos[None, [0, 2]])[0]
                    parts.append(shift_uv(m_transform(mesh, pos - origin, R), uv_rng))
        # the kerb: a step up from the shoulder to the verge, on both sides
        kerb_w = conf.kerb_width if conf.kerb_height > 0 else 0.0
        if conf.kerb_height > 0:
            for side in (1, -1):
                d = prof.clear_hi + kerb_w / 2 if side > 0 else prof.clear_lo - kerb_w / 2
                parts.append(shift_uv(self._strip(c * L, (c + 1) * L, d, kerb_w, conf.kerb_height,
                                                  Material.CONCRETE, origin, sink=0.1), uv_rng))
        # low walls and hedges: runs along the verge, close to the road

        def runs(per_100m, heights, thickness, materials):
            for _ in range(rng.poisson(per_100m * L / 100.0 * 2)):
                side = 1 if rng.random() < 0.5 else -1
                s0 = rng.uniform(c * L, (c + 1) * L)
                length = rng.uniform(*conf.roadside_run_length)
                h = rng.uniform(*heights)
                thick = rng.uniform(*thickness)
                gap = rng.uniform(*conf.roadside_setback)
                mat = materials[int(rng.integers(len(materials)))]
                edge = (prof.clear_hi if side > 0 else -prof.clear_lo) + kerb_w
                d = side * (edge + gap + thick / 2)
                parts.append(shift_uv(self._strip(s0, s0 + length, d, thick, h, mat, origin), uv_rng))

        runs(conf.low_walls_per_100m, conf.low_wall_height, (0.25, 0.4), (Material.BRICK, Material.CONCRETE))
        runs(conf.hedges_per_100m, conf.hedge_height, (0.6, 1.2), (Material.HEDGE,))
        return parts

    def _strip(self, s0: float, s1: float, d: float, width: float, height: float, material: Material,
               origin: np.ndarray, sink: float = 0.2) -> np.ndarray:
        """A wall, hedge or kerb of ``width`` × ``height`` (m) whose centre line follows the path at lateral
        offset ``d`` from arc length ``s0`` to ``s1``: one box per segment, each along the grade and
        lengthened to close the joints at bends, sunk ``sink`` into the ground. The texture runs on along
        the strip (boxes that each started it afresh would repeat every segment). Segments whose
        footprint would reach the road or shoulders (a path that comes back near itself) are left out.
        Returns (N, 12) vertices relative to ``origin`` (empty if no segment remains).
        """
        probe = np.linspace(s0, s1, max(2, int(np.ceil(s1 - s0)) + 1))
        _, t, _ = self.path.frame_at(probe)
        head = np.unwrap(np.arctan2(t[:, 0], t[:, 2]))
        kappa = float(np.abs(np.diff(head)).max() / max(probe[1] - probe[0], 1e-9))
        # chords leave the curve by kappa·step²/8: at most 2 cm
        step = float(np.clip(np.sqrt(0.16 / max(kappa, 1e-9)), 1.0, 5.0))
        ss = np.linspace(s0, s1, max(1, int(np.ceil((s1 - s0) / step))) + 1)
        p, _, r = self.path.frame_at(ss)
        pts = p + d * r
        mid = (pts[:-1] + pts[1:]) / 2
        ok = self._clear_of_path(mid[:, [0, 2]], np.full(len(mid), max(width / 2 - 0.03, 0.0)))
        ok &= self._clear_of_path(pts[:-1, [0, 2]], np.full(len(mid), max(width / 2 - 0.03, 0.0)))
        ok &= self._clear_of_path(pts[1:, [0, 2]], np.full(len(mid), max(width / 2 - 0.03, 0.0)))
        seg = pts[1:] - pts[:-1]
        lengths = np.linalg.norm(seg, axis=1)
        ang = np.abs(np.diff(np.unwrap(np.arctan2(seg[:, 0], seg[:, 2]))))
        bend = np.concatenate([[0.0], ang]) + np.concatenate([ang, [0.0]])  # at each segment's two joints
        along = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
        tile = TILE_METRES[material]
        local = box(np.zeros(3), (1.0, 1.0, 1.0), np.eye(3), material)
        out = []
        for k in np.flatnonzero(ok & (lengths > 1e-6)):
            z = seg[k] / lengths[k]
            x = np.cross([0.0, 1.0, 0.0], z)
            x /= np.linalg.norm(x)
            R = np.stack([x, np.cross(z, x), z], 1)
            ext = lengths[k] + width * bend[k] / 2 + 0.02
            m = local.copy()
            m[:, 0:3] *= np.array([width, height + sink, ext], np.float32)
            m[:, 1] += np.float32(sink)
            u = m[:, 2] + np.float32(along[k] + lengths[k] / 2)  # metres along the strip
            n = m[:, 3:6]
            side_face, top_face = np.abs(n[:, 0]) > 0.5, np.abs(n[:, 1]) > 0.5
            m[:, 6] = np.where(side_face, u, m[:, 0]) / tile
            m[:, 7] = np.where(top_face, u, m[:, 1]) / tile
            out.append(m_transform(m, mid[k] - origin, R))
        return np.concatenate(out) if out else np.zeros((0, VERTEX_FLOATS), np.float32)

    # ---------- street lamps (lights for the night shader; a pole and an emissive head)
    def _make_lamps(self) -> np.ndarray:
        """Lamp head positions (K, 3) along the right kerb every ``lamp_spacing`` m (none if 0)."""
        if self.lamp_spacing <= 0:
            return np.zeros((0, 3))
        s = np.arange(self.path.s[0], self.path.s[-1], self.lamp_spacing)
        p, t, r = self.path.frame_at(s)
        off = self.profile.clear_hi + 0.5
        base = p + off * r
        ok = self._clear_of_path(base[:, [0, 2]], np.full(len(base), 0.3))
        base = base[ok]
        base[:, 1] = self.path.ground_height(base[:, [0, 2]]) - self.lamp_height
        return base

    def _lamps_in_chunk(self, c: int) -> np.ndarray:
        if not len(self._lamps):
            return self._lamps
        _, idx = self.path.nearest(self._lamps[:, [0, 2]])
        s = self.path.s[idx]
        L = self.conf.chunk_length
        return self._lamps[(s >= c * L) & (s < (c + 1) * L)]

    @property
    def lamps(self) -> np.ndarray:
        return self._lamps

    # ---------- moving objects
    def _make_moving(self) -> list[MovingObject]:
        conf, prof = self.conf, self.profile
        rng = np.random.default_rng([self.seed, 23])
        span_lo, span_hi = self.path.s[0] + 10, self.path.s[-1] - 10
        length_km = (span_hi - span_lo) / 1000.0
        objects: list[MovingObject] = []

        def stream(kind, per_km, speed, d, spacing):
            """A lane of objects at one common speed, so that none runs through another."""
            n = rng.poisson(per_km * length_km)
            if n == 0:
                return
            starts = np.sort(rng.uniform(span_lo, span_hi, n))
            starts = starts[np.concatenate([[True], np.diff(starts) > spacing])]
            for s0 in starts:
                # start position so that the object is at s0 in the middle of the sequence
                objects.append(MovingObject(0, kind, float(s0 - speed * self.duration / 2), float(speed),
                                            float(d), float(rng.uniform(0.35, 1.0))))

        lw = prof.lane_width
        if conf.layout is Layout.ROAD:
            v_same = rng.uniform(*conf.car_speed)
            v_onc = rng.uniform(*conf.car_speed)
            if prof.lanes_left >= 2:
                stream("car", conf.cars_same_per_km, v_same, -lw, 12.0)
                stream("car", conf.cars_oncoming_per_km, -v_onc, -prof.lanes_left * lw, 12.0)
            elif prof.lanes_left == 1:
                stream("car", conf.cars_oncoming_per_km, -v_onc, -lw, 12.0)
        if conf.layout is Layout.ROAD:  # pedestrians on the sidewalks, cyclists on the left edge
            walk = {1: prof.road_hi + prof.shoulder / 2, -1: prof.road_lo - prof.shoulder / 2}
            cycle_d = prof.road_lo + 0.8
        else:  # park: keep to the path edges, clear of the camera in the middle
            half = (prof.road_hi - prof.road_lo) / 2
            walk = {1: half - 0.6, -1: -(half - 0.6)}
            cycle_d = -(half - 1.3)
        for direction in (1, -1):
            v_p = rng.uniform(*conf.pedestrian_speed) * direction
            stream("pedestrian", conf.pedestrians_per_km / 2, v_p, walk[direction], 2.0)
        v_c = rng.uniform(*conf.cyclist_speed)
        stream("cyclist", conf.cyclists_per_km, -v_c, cycle_d, 6.0)
        for k, o in enumerate(objects):
            o.oid = k + 1
        return objects


#: variation-layer tiles per material tile on objects (irrational-ish, so the two patterns never line up)
OBJECT_MACRO_SCALE = 0.2913

#: materials whose uv maps one whole face (0..1) rather than tiling metres: never shifted
_UNIT_UV = (Material.SIGN, Material.CAR, Material.WHITE)


def shift_uv(m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Vertices (N, 12) with one random texture offset for the whole object.

    Without it every box starts its texture at the same corner, so every fence post, wall
    and building shows the same patch: repeated descriptors that a ratio test rejects.
    """
    tiled = ~np.isin(m[:, 10], [float(x) for x in _UNIT_UV])
    out = object_macro_uv(m, rng.uniform(0.0, 1.0, 2))
    out[tiled, 6:8] += rng.uniform(0.0, 1.0, 2).astype(np.float32)
    return out


def object_macro_uv(m: np.ndarray, offset: np.ndarray = np.zeros(2)) -> np.ndarray:
    """Vertices (N, 12) whose second uv samples the variation layer at a scale incommensurate
    with the material's tile, from ``offset`` (2,), so that two objects of one material never
    look alike (moving objects get their offset as a uniform instead)."""
    out = m.copy()
    out[:, 8:10] = m[:, 6:8] * np.float32(OBJECT_MACRO_SCALE) + np.asarray(offset, np.float32)
    return out


def m_transform(m: np.ndarray, base: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Vertices (N, 12) rotated by ``R`` and moved to ``base`` (positions and normals)."""
    out = m.copy()
    out[:, 0:3] = m[:, 0:3] @ R.T + base
    out[:, 3:6] = m[:, 3:6] @ R.T
    return out
