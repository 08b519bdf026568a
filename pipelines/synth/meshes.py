"""Triangle-soup primitives (boxes, prisms, blobs) in the renderer's vertex layout.

A vertex is 12 float32: position (3), normal (3), uv (2), ground uv (2), material layer,
emission. Positions are in the local frame of whatever owns the mesh (a tile, a chunk, a
moving object): KITTI axes, x right, y down, z forward. ``uv`` is in texture tiles, i.e.
metres divided by the material's tile size, or 0..1 per face for whole-face textures.
"""

from __future__ import annotations

import numpy as np

from .textures import TILE_METRES, Material

VERTEX_FLOATS = 12
VERTEX_FORMAT = "3f 3f 2f 2f 2f"
VERTEX_ATTRS = ("in_pos", "in_nrm", "in_uv", "in_guv", "in_mat")

# the six faces of a unit box: (normal, u axis, v axis); v points down the face (texture rows)
_FACES = [
    (np.array([0.0, 0, 1]), np.array([-1.0, 0, 0]), np.array([0.0, 1, 0])),  # front (+z)
    (np.array([0.0, 0, -1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])),  # back
    (np.array([1.0, 0, 0]), np.array([0.0, 0, 1]), np.array([0.0, 1, 0])),  # right (+x)
    (np.array([-1.0, 0, 0]), np.array([0.0, 0, -1]), np.array([0.0, 1, 0])),  # left
    (np.array([0.0, -1, 0]), np.array([1.0, 0, 0]), np.array([0.0, 0, 1])),  # top (−y is up)
    (np.array([0.0, 1, 0]), np.array([1.0, 0, 0]), np.array([0.0, 0, -1])),  # bottom
]


def yaw_matrix(yaw: float) -> np.ndarray:
    """Rotation about the (down) y axis by ``yaw`` radians: forward z turns towards +x."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _pack(pos, nrm, uv, mat, emit):
    """Triangles (n/3 of them) into vertex rows, each wound clockwise seen from outside along its
    outward normal ``nrm`` (the renderer culls the other side: closed meshes only)."""
    pos, nrm, uv = np.array(pos, dtype=np.float64), np.asarray(nrm, dtype=np.float64), np.array(uv, np.float64)
    p = pos.reshape(-1, 3, 3)
    wrong = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), nrm.reshape(-1, 3, 3)[:, 0]) > 0
    if wrong.any():  # swap the last two corners of triangles wound the other way
        for a in (pos, uv):
            t = a.reshape(len(p), 3, -1)
            t[wrong, 1], t[wrong, 2] = t[wrong, 2].copy(), t[wrong, 1].copy()
    n = len(pos)
    out = np.zeros((n, VERTEX_FLOATS), np.float32)
    out[:, 0:3] = pos
    out[:, 3:6] = nrm
    out[:, 6:8] = uv
    out[:, 10] = float(mat)
    out[:, 11] = float(emit)
    return out


def box(
    base: np.ndarray,
    size: tuple[float, float, float],
    R: np.ndarray,
    material: Material,
    unit_uv: bool = False,
    emit: float = 0.0,
    faces: tuple[int, ...] = (0, 1, 2, 3, 4, 5),
    face_materials: dict[int, Material] | None = None,
) -> np.ndarray:
    """A box standing on ``base`` (centre of its bottom face); ``size`` = (width x, height, length z).

    ``R`` (3, 3) orients the box's local axes. Returns (6·2·3 per face, 12) float32.
    """
    w, h, l = size
    half = np.array([w / 2, h / 2, l / 2])
    centre_local = np.array([0.0, -h / 2, 0.0])
    chunks = []
    for k in faces:
        n, ua, va = _FACES[k]
        mat = (face_materials or {}).get(k, material)
        t = 1.0 if unit_uv else TILE_METRES[mat]
        c = centre_local + n * half
        eu = ua * np.abs(ua @ half)
        ev = va * np.abs(va @ half)
        corners = np.array([c - eu - ev, c + eu - ev, c + eu + ev, c - eu + ev])
        if unit_uv:
            uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64)
        else:
            lu, lv = 2 * np.abs(ua @ half), 2 * np.abs(va @ half)
            uv = np.array([[0, 0], [lu, 0], [lu, lv], [0, lv]]) / t
        tri = [0, 1, 2, 0, 2, 3]
        pos = corners[tri] @ R.T + base
        chunks.append(_pack(pos, np.tile(R @ n, (6, 1)), uv[tri], mat, emit))
    return np.concatenate(chunks)


def prism(
    base: np.ndarray,
    radius: float,
    height: float,
    sides: int,
    material: Material,
    R: np.ndarray | None = None,
    emit: float = 0.0,
    top: bool = True,
) -> np.ndarray:
    """Upright ``sides``-gon prism (trunks, poles) standing on ``base``. Returns (N, 12)."""
    R = np.eye(3) if R is None else R
    t = TILE_METRES[material]
    a = np.linspace(0, 2 * np.pi, sides + 1)
    ring = np.stack([np.sin(a), np.zeros_like(a), np.cos(a)], 1) * radius
    circ = 2 * np.pi * radius
    out = []
    for i in range(sides):
        p0, p1 = ring[i], ring[i + 1]
        q = np.array([p0, p1, p1 + [0, -height, 0], p0 + [0, -height, 0]])
        uv = (
            np.array(
                [
                    [i / sides * circ, height],
                    [(i + 1) / sides * circ, height],
                    [(i + 1) / sides * circ, 0],
                    [i / sides * circ, 0],
                ]
            )
            / t
        )
        n = (p0 + p1) / 2
        n = n / np.linalg.norm(n)
        tri = [0, 1, 2, 0, 2, 3]
        out.append(_pack(q[tri] @ R.T + base, np.tile(R @ n, (6, 1)), uv[tri], material, emit))
    if top:
        for i in range(sides):
            q = np.array([[0, -height, 0], ring[i] + [0, -height, 0], ring[i + 1] + [0, -height, 0]])
            out.append(
                _pack(q @ R.T + base, np.tile(R @ np.array([0, -1.0, 0]), (3, 1)), q[:, [0, 2]] / t, material, emit)
            )
    return np.concatenate(out)


def _icosphere() -> tuple[np.ndarray, np.ndarray]:
    t = (1 + 5**0.5) / 2
    v = np.array(
        [
            [-1, t, 0],
            [1, t, 0],
            [-1, -t, 0],
            [1, -t, 0],
            [0, -1, t],
            [0, 1, t],
            [0, -1, -t],
            [0, 1, -t],
            [t, 0, -1],
            [t, 0, 1],
            [-t, 0, -1],
            [-t, 0, 1],
        ],
        float,
    )
    f = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ]
    )
    return v / np.linalg.norm(v, axis=1, keepdims=True), f


_ICO_V, _ICO_F = _icosphere()


def blob(
    centre: np.ndarray, radii: np.ndarray, material: Material, rng: np.random.Generator, roughness: float = 0.15
) -> np.ndarray:
    """A lumpy ellipsoid (foliage, bushes): an icosahedron with jittered radii. Returns (60, 12)."""
    v = _ICO_V * (1 + roughness * rng.uniform(-1, 1, (len(_ICO_V), 1))) * radii
    tri = v[_ICO_F.ravel()]
    nrm = np.cross(tri[1::3] - tri[0::3], tri[2::3] - tri[0::3])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True) + 1e-12
    nrm *= np.sign(np.einsum("ij,ij->i", nrm, tri[0::3] + tri[1::3] + tri[2::3]))[:, None]  # outward
    nrm = np.repeat(nrm, 3, 0)
    t = TILE_METRES[material]
    # planar projection per face normal keeps texel density even without seams in one direction
    ax = np.argmax(np.abs(nrm), 1)
    uv = np.where(ax[:, None] == 0, tri[:, [2, 1]], np.where(ax[:, None] == 1, tri[:, [0, 2]], tri[:, [0, 1]]))
    return _pack(tri + centre, nrm, (uv + centre[[0, 2]]) / t, material, 0.0)


def car_mesh(
    length: float = 4.3, width: float = 1.8, height: float = 1.45, emit_front: float = 1.0, emit_back: float = 0.4
) -> np.ndarray:
    """A car in its own frame (origin on the ground under its centre, facing +z)."""
    I = np.eye(3)
    body_h = height * 0.55
    parts = [
        box(np.array([0, -0.3, 0]), (width, body_h, length), I, Material.CAR, unit_uv=True),
        box(
            np.array([0, -0.3 - body_h, -0.1 * length]),
            (width * 0.9, height - body_h - 0.3, length * 0.55),
            I,
            Material.CAR,
            unit_uv=True,
        ),
    ]
    for sx in (-1, 1):
        for sz in (-1, 1):
            parts.append(
                box(np.array([sx * (width / 2 - 0.15), 0, sz * length * 0.32]), (0.3, 0.62, 0.62), I, Material.ASPHALT)
            )
        # lamps: small emissive boxes just proud of the front and back faces
        parts.append(
            box(
                np.array([sx * width * 0.33, -0.55, length / 2 + 0.01]),
                (0.3, 0.14, 0.02),
                I,
                Material.WHITE,
                emit=emit_front,
            )
        )
        parts.append(
            box(
                np.array([sx * width * 0.36, -0.7, -length / 2 - 0.01]),
                (0.25, 0.12, 0.02),
                I,
                Material.WHITE,
                emit=emit_back,
            )
        )
    return np.concatenate(parts)


def pedestrian_mesh(height: float = 1.75) -> np.ndarray:
    I = np.eye(3)
    leg = height * 0.47
    return np.concatenate(
        [
            box(np.array([-0.11, 0, 0]), (0.14, leg, 0.18), I, Material.CLOTH),
            box(np.array([0.11, 0, 0]), (0.14, leg, 0.18), I, Material.CLOTH),
            box(np.array([0, -leg, 0]), (0.44, height * 0.34, 0.24), I, Material.CLOTH),
            box(np.array([0, -leg - height * 0.36, 0]), (0.2, height * 0.17, 0.22), I, Material.CONCRETE),
        ]
    )


def cyclist_mesh() -> np.ndarray:
    I = np.eye(3)
    return np.concatenate(
        [
            prism(np.array([0.025, -0.34, 0.55]), 0.34, 0.05, 8, Material.METAL, R=_roll90()),
            prism(np.array([0.025, -0.34, -0.55]), 0.34, 0.05, 8, Material.METAL, R=_roll90()),
            box(np.array([0, -0.35, 0]), (0.08, 0.45, 1.1), I, Material.METAL),
            box(np.array([0, -0.8, -0.1]), (0.4, 0.62, 0.3), I, Material.CLOTH),
            box(np.array([0, -1.42, 0.0]), (0.2, 0.28, 0.22), I, Material.CONCRETE),
        ]
    )


def _roll90() -> np.ndarray:
    # lay a prism's axis along x (a wheel seen from the side)
    return np.array([[0, 1.0, 0], [-1.0, 0, 0], [0, 0, 1.0]])


# ---------- per-object placement of a mesh: pose and texture offsets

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


def object_macro_uv(m: np.ndarray, offset: np.ndarray | None = None) -> np.ndarray:
    """Vertices (N, 12) whose second uv samples the variation layer at a scale incommensurate
    with the material's tile, from ``offset`` (2,), so that two objects of one material never
    look alike (moving objects get their offset as a uniform instead)."""
    out = m.copy()
    out[:, 8:10] = m[:, 6:8] * np.float32(OBJECT_MACRO_SCALE) + np.asarray(
        np.zeros(2) if offset is None else offset, np.float32
    )
    return out


def m_transform(m: np.ndarray, base: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Vertices (N, 12) rotated by ``R`` and moved to ``base`` (positions and normals)."""
    out = m.copy()
    out[:, 0:3] = m[:, 0:3] @ R.T + base
    out[:, 3:6] = m[:, 3:6] @ R.T
    return out
