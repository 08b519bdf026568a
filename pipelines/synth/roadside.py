"""The static objects along the path, chunk by chunk (the parts of a scene chunk that are not lamps).

:meth:`Roadside.scattered` places buildings, trees, poles, signs, walls, delineators, fences,
bushes and far features beside the road (Poisson counts per 100 m of each side, each at a
setback beyond the shoulder); :meth:`Roadside.road_edge` lines the road edge itself with parked
cars, a kerb, low walls and hedges. Each draws from its own random stream keyed by the scene
seed and the chunk, so a chunk's bytes depend only on those and the path, and changing one
kind of object leaves the others where they were. Vertices are (N, 12), relative to the chunk
origin (:mod:`.meshes`' layout).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .config import Layout, SceneConfig
from .meshes import VERTEX_FLOATS, blob, box, car_mesh, m_transform, prism, shift_uv, yaw_matrix
from .road import RoadProfile, ScenePath, clear_of_path
from .textures import TILE_METRES, Material

#: one scattered object's mesh from ``(rng, conf, base, yaw)``: ``base`` its foot point relative to the
#: chunk origin, ``yaw`` the path's heading there; its draws come from ``rng``; returns (N, 12) vertices
Maker = Callable[[np.random.Generator, SceneConfig, np.ndarray, float], np.ndarray]


def _building(rng: np.random.Generator, conf: SceneConfig, base: np.ndarray, yaw: float) -> np.ndarray:
    """A building: a box of ``building_size`` × ``building_height`` in facade, brick or concrete, roofed,
    turned a little off the path's heading. Returns (N, 12) vertices."""
    w = rng.uniform(*conf.building_size)
    l = rng.uniform(*conf.building_size)
    h = rng.uniform(*conf.building_height)
    wall = [Material.FACADE, Material.BRICK, Material.CONCRETE][int(rng.integers(3))]
    R = yaw_matrix(yaw + rng.normal(0, 0.05))
    return box(base + [0, 0.3, 0], (w, h + 0.3, l), R, wall, face_materials={4: Material.ROOF})


def _tree(rng: np.random.Generator, conf: SceneConfig, base: np.ndarray, yaw: float) -> np.ndarray:
    """A tree of ``tree_height``: a bark trunk and a crown of two to four foliage blobs. Returns (N, 12) vertices."""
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


def _pole(rng: np.random.Generator, conf: SceneConfig, base: np.ndarray, yaw: float) -> np.ndarray:
    """A metal pole 5-8 m tall. Returns (N, 12) vertices."""
    h = rng.uniform(5.0, 8.0)
    return prism(base + [0, 0.2, 0], 0.09, h + 0.2, 6, Material.METAL)


def _sign(rng: np.random.Generator, conf: SceneConfig, base: np.ndarray, yaw: float) -> np.ndarray:
    """A road sign: a metal post 2-3 m tall with a panel facing the traffic. Returns (N, 12) vertices."""
    R = yaw_matrix(yaw + np.pi + rng.normal(0, 0.2))
    h = rng.uniform(2.0, 3.0)
    return np.concatenate(
        [
            prism(base + [0, 0.2, 0], 0.05, h + 0.2, 6, Material.METAL),
            box(
                base + [0, -h + 0.3, -0.08],
                (rng.uniform(0.7, 1.4), rng.uniform(0.6, 1.0), 0.05),
                R,
                Material.SIGN,
                unit_uv=True,
            ),
        ]
    )


def _wall(rng: np.random.Generator, conf: SceneConfig, base: np.ndarray, yaw: float) -> np.ndarray:
    """A wall 6-14 m long along the path: a hedge in a park, brick elsewhere. Returns (N, 12) vertices."""
    layout_park = conf.layout is Layout.PARK
    mat = Material.HEDGE if layout_park else Material.BRICK
    h = rng.uniform(0.8, 1.6) if layout_park else rng.uniform(1.0, 2.5)
    return box(base + [0, 0.2, 0], (0.5, h + 0.2, rng.uniform(6, 14)), yaw_matrix(yaw), mat)


def _delineator(rng: np.random.Generator, conf: SceneConfig, base: np.ndarray, yaw: float) -> np.ndarray:
    """A white marker post about 1 m tall with a dark band. Returns (N, 12) vertices."""
    h = rng.uniform(0.9, 1.1)
    R = yaw_matrix(yaw)
    return np.concatenate(
        [
            box(base + [0, 0.1, 0], (0.12, h + 0.1, 0.12), R, Material.WHITE),
            box(base + [0, -h + 0.35, 0], (0.13, 0.18, 0.13), R, Material.ASPHALT),
        ]
    )


def _fence(rng: np.random.Generator, conf: SceneConfig, base: np.ndarray, yaw: float) -> np.ndarray:
    """A wooden or metal fence along the path: four to eleven posts and two rails. Returns (N, 12) vertices."""
    n_posts = int(rng.integers(4, 12))
    gap = rng.uniform(2.0, 3.0)
    h = rng.uniform(0.9, 1.4)
    R = yaw_matrix(yaw)
    along = R @ np.array([0.0, 0.0, 1.0])
    mat = Material.BARK if rng.random() < 0.6 else Material.METAL
    out = [
        box(base + along * (k - (n_posts - 1) / 2) * gap + [0, 0.2, 0], (0.12, h + 0.2, 0.12), R, mat)
        for k in range(n_posts)
    ]
    length = (n_posts - 1) * gap
    for y in (h * 0.45, h * 0.9):
        out.append(box(base + [0, -y + 0.05, 0], (0.05, 0.1, length), R, mat))
    return np.concatenate(out)


def _bush(rng: np.random.Generator, conf: SceneConfig, base: np.ndarray, yaw: float) -> np.ndarray:
    """A bush of ``bush_size``: one to three hedge or foliage blobs. Returns (N, 12) vertices."""
    mat = Material.HEDGE if rng.random() < 0.5 else Material.FOLIAGE
    out = []
    for _ in range(int(rng.integers(1, 4))):
        r = rng.uniform(*conf.bush_size) / 2
        off = rng.normal(0, r * 0.6, 3)
        cen = base + np.array([off[0], -r * rng.uniform(0.5, 0.8), off[2]])
        out.append(blob(cen, r * np.array([1.0, rng.uniform(0.6, 0.9), rng.uniform(0.8, 1.3)]), mat, rng))
    return np.concatenate(out)


def _far(rng: np.random.Generator, conf: SceneConfig, base: np.ndarray, yaw: float) -> np.ndarray:
    """A far feature, 30-80 m wide: a hill, or a copse of four to eight foliage blobs. Returns (N, 12) vertices."""
    w = rng.uniform(30, 80)
    h = rng.uniform(8, 30)
    if rng.random() < 0.5:
        return blob(base + [0, -h * 0.3, 0], np.array([w / 2, h, w / 3]), Material.HILL, rng, 0.25)
    out = []
    for _k in range(int(rng.integers(4, 9))):
        cen = base + np.array([rng.uniform(-w / 2, w / 2), -rng.uniform(4, 9), rng.uniform(-6, 6)])
        out.append(blob(cen, rng.uniform(3, 6, 3), Material.FOLIAGE, rng))
    return np.concatenate(out)


@dataclass
class Roadside:
    """Builds the static objects of chunk ``c`` (arc length ``c·L … (c+1)·L``, ``L`` = ``chunk_length``)."""

    path: ScenePath
    profile: RoadProfile
    conf: SceneConfig
    seed: int

    def clear_of_path(self, xz: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """:func:`.road.clear_of_path` on this scene's path and profile."""
        return clear_of_path(self.path, self.profile, xz, radius)

    def scattered(self, c: int, origin: np.ndarray, uv_rng: np.random.Generator) -> list[np.ndarray]:
        """The objects scattered beside the road in chunk ``c`` (vertices relative to ``origin``),
        placed with the stream ``(seed, 11, c)``; texture offsets come from ``uv_rng``."""
        conf = self.conf
        rng = np.random.default_rng([self.seed, 11, c + 1_000_000])
        # (count per 100 m of each side, setback range beyond the shoulder, footprint radius, mesh), in draw order
        kinds: list[tuple[float, tuple[float, float], float, Maker]] = [
            (conf.buildings_per_100m, conf.building_setback, conf.building_size[1] * 0.6, _building),
            (conf.trees_per_100m, conf.tree_setback, 1.5, _tree),
            (conf.poles_per_100m, (0.3, 1.0), 0.2, _pole),
            (conf.signs_per_100m, (0.3, 1.0), 0.8, _sign),
            (conf.walls_per_100m, (1.0, 8.0), 7.0, _wall),
            (conf.far_features_per_100m, conf.far_distance, 30.0, _far),
            (conf.delineators_per_100m, (0.2, 0.6), 0.15, _delineator),
            (conf.fences_per_100m, conf.fence_setback, 0.5, _fence),
            (conf.bushes_per_100m, conf.bush_setback, conf.bush_size[1], _bush),
        ]
        parts: list[np.ndarray] = []
        for count_per_100m, setback_range, radius, make in kinds:
            parts.extend(self._place(c, origin, rng, uv_rng, count_per_100m, setback_range, radius, make))
        return parts

    def _place(
        self,
        c: int,
        origin: np.ndarray,
        rng: np.random.Generator,
        uv_rng: np.random.Generator,
        count_per_100m: float,
        setback_range: tuple[float, float],
        radius: float,
        make: Maker,
    ) -> list[np.ndarray]:
        """The objects of one kind in chunk ``c`` → their meshes (vertices relative to ``origin``).

        A Poisson count of ``count_per_100m`` per 100 m of each side, each at a uniform arc length on a
        random side, ``radius`` (its footprint) plus a setback drawn from
        ``setback_range`` beyond the shoulder, on the ground; one whose footprint would reach the road
        (a path that comes back near itself) is left out. Draws from ``rng``, texture offsets from ``uv_rng``."""
        prof, L = self.profile, self.conf.chunk_length
        parts: list[np.ndarray] = []
        n = rng.poisson(count_per_100m * L / 100.0 * 2)
        for _ in range(n):
            s = rng.uniform(c * L, (c + 1) * L)
            side = rng.choice([-1, 1])
            edge = prof.clear_hi if side > 0 else -prof.clear_lo
            off = edge + radius + rng.uniform(*setback_range)
            p, t, r = self.path.frame_at(np.array([s]))
            pos = p[0] + side * off * r[0]
            if not self.clear_of_path(pos[None, [0, 2]], np.array([radius]))[0]:
                continue
            pos[1] = self.path.ground_height(pos[None, [0, 2]])[0]
            yaw = np.arctan2(t[0, 0], t[0, 2])
            parts.append(shift_uv(make(rng, self.conf, pos - origin, yaw), uv_rng))
        return parts

    # ---------- close roadside clutter: parked cars, kerbs, low walls and hedges along the road edge
    def road_edge(self, c: int, origin: np.ndarray, uv_rng: np.random.Generator) -> list[np.ndarray]:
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
        for side in (1,) if int(conf.parked_car_sides) == 1 else (1, -1):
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
                parts.append(
                    shift_uv(
                        self.strip(
                            c * L, (c + 1) * L, d, kerb_w, conf.kerb_height, Material.CONCRETE, origin, sink=0.1
                        ),
                        uv_rng,
                    )
                )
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
                parts.append(shift_uv(self.strip(s0, s0 + length, d, thick, h, mat, origin), uv_rng))

        runs(conf.low_walls_per_100m, conf.low_wall_height, (0.25, 0.4), (Material.BRICK, Material.CONCRETE))
        runs(conf.hedges_per_100m, conf.hedge_height, (0.6, 1.2), (Material.HEDGE,))
        return parts

    def strip(
        self,
        s0: float,
        s1: float,
        d: float,
        width: float,
        height: float,
        material: Material,
        origin: np.ndarray,
        sink: float = 0.2,
    ) -> np.ndarray:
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
        if self.path.bank is not None:  # on the banked road, not level with its centre line
            pts[:, 1] += d * np.tan(self.path.bank_at(ss))
        mid = (pts[:-1] + pts[1:]) / 2
        ok = self.clear_of_path(mid[:, [0, 2]], np.full(len(mid), max(width / 2 - 0.03, 0.0)))
        ok &= self.clear_of_path(pts[:-1, [0, 2]], np.full(len(mid), max(width / 2 - 0.03, 0.0)))
        ok &= self.clear_of_path(pts[1:, [0, 2]], np.full(len(mid), max(width / 2 - 0.03, 0.0)))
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
