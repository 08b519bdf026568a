"""Scene building along a camera trajectory: ground, roadside structure and moving objects.

The scene is generated lazily, piece by piece, as the camera approaches: ground *tiles*
(a height field on a square grid) and static *chunks* (the objects along 40 m of path).
Each piece depends only on the scene seed, its key and the path, so memory stays bounded
however long the sequence is, and the bytes do not depend on the order pieces are built in.

Coordinates: the world frame of the trajectory (KITTI axes, y down, gravity +y), laid out
along the path in path coordinates (:mod:`.road`). What a chunk holds comes from
:mod:`.roadside` (plus the street lamps, here), what moves from :mod:`.traffic`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import SceneConfig
from .meshes import VERTEX_FLOATS, box, prism
from .road import RoadProfile, ScenePath
from .roadside import Roadside
from .textures import Material
from .traffic import make_traffic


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
    first: np.ndarray  # (P,) int
    count: np.ndarray  # (P,) int
    centre: np.ndarray  # (P, 3)
    radius: np.ndarray  # (P,)

    @classmethod
    def from_parts(cls, key: tuple, origin: np.ndarray, parts: list[np.ndarray]) -> Piece:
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


class Scene:
    """Everything static and moving in one synthetic sequence."""

    def __init__(
        self,
        poses: np.ndarray,
        conf: SceneConfig,
        camera_height_m: float,
        seed: int,
        fps: float,
        lamp_spacing: float = 0.0,
        lamp_height: float = 6.0,
        road_normals: np.ndarray | None = None,
        bank: np.ndarray | None = None,
        stands: list[list[float]] | None = None,
    ):
        """``road_normals``, ``bank``: the trajectory's road profile (:class:`.trajectory.TrajectoryWindow`);
        ``stands``: its standing intervals [[t_from, t_to], ...] s, where cars may cross ahead."""
        self.conf = conf
        self.lamp_spacing, self.lamp_height = float(lamp_spacing), float(lamp_height)
        self.seed = int(seed)
        self.path = ScenePath(poses, camera_height_m, road_normals, bank)
        self.profile = RoadProfile.from_config(conf)
        self.roadside = Roadside(self.path, self.profile, conf, self.seed)
        self.duration = (len(poses) - 1) / fps
        # where the camera stands: its horizontal arc length at the stand's first frame
        walked = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :3, 3][:, [0, 2]], axis=0), axis=1))])
        stops = [(t0, t1, float(walked[min(int(np.ceil(t0 * fps - 1e-9)), len(poses) - 1)])) for t0, t1 in stands or []]
        self.moving = (
            make_traffic(self.path, self.profile, conf, self.seed, self.duration, stops) if conf.moving_objects else []
        )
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

    def _build_chunk(self, c: int) -> Piece:
        uv_rng = np.random.default_rng([self.seed, 13, c + 1_000_000])  # own stream: placement stays as it was
        L = self.conf.chunk_length
        p_mid, _, _ = self.path.frame_at(np.array([(c + 0.5) * L]))
        origin = p_mid[0].copy()
        parts = self.roadside.scattered(c, origin, uv_rng)
        parts.extend(self.roadside.road_edge(c, origin, uv_rng))
        for lamp in self._lamps_in_chunk(c):
            parts.append(
                prism(lamp + [0, self.lamp_height, 0] - origin, 0.1, self.lamp_height, 6, Material.METAL, top=False)
            )
            parts.append(box(lamp - origin + [0, 0.05, 0], (0.5, 0.25, 0.8), np.eye(3), Material.WHITE, emit=1.0))
        return Piece.from_parts(("chunk", c), origin, parts)

    # ---------- street lamps (lights for the night shader; a pole and an emissive head)
    def _make_lamps(self) -> np.ndarray:
        """Lamp head positions (K, 3) along the right kerb every ``lamp_spacing`` m (none if 0)."""
        if self.lamp_spacing <= 0:
            return np.zeros((0, 3))
        s = np.arange(self.path.s[0], self.path.s[-1], self.lamp_spacing)
        p, t, r = self.path.frame_at(s)
        off = self.profile.clear_hi + 0.5
        base = p + off * r
        ok = self.roadside.clear_of_path(base[:, [0, 2]], np.full(len(base), 0.3))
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
