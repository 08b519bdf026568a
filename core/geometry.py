"""SE(3) helpers: rotations, quaternions, Euler angles, relative motion and trajectory composition.

Conventions (used everywhere in pairvo):

* A pose ``T`` (4×4) maps camera coordinates to world coordinates (``x_w = T @ x_c``),
  as in KITTI ``poses.txt`` and TUM ``groundtruth.txt``.
* The relative motion of pair ``t`` is ``T_t⁻¹ · T_{t+1}``, expressed in camera ``t``'s axes
  (KITTI: x right, y down, z forward). A 6-DoF vector is ``[tx, ty, tz, rx, ry, rz]``:
  translation in metres, then the rotation vector (axis × angle, radians).
* Trajectories are rebuilt by right-multiplying relative motions; poses are never subtracted.
* Quaternion component order is always explicit (:class:`QuatOrder`): TUM writes x y z w,
  EuRoC writes w x y z.

Every function accepts a batch: leading dimensions ``...`` are carried through.
"""

from __future__ import annotations

from enum import Enum

import numpy as np

#: Default tolerance for ``R·Rᵀ = I`` checks. KITTI ground truth is orthonormal to ~1e-6;
#: estimates written with 6 significant digits drift to ~1e-5.
ORTHONORMAL_TOL = 1e-3


class QuatOrder(str, Enum):
    """Component order of a quaternion on disk."""

    XYZW = "xyzw"  # TUM RGB-D, ROS, AirSim recordings
    WXYZ = "wxyz"  # EuRoC MAV, Eigen's coefficient constructor


def _as_float(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64)


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix. ``v``: (..., 3) → (..., 3, 3)."""
    v = _as_float(v)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues' formula. ``rotvec``: (..., 3) radians → (..., 3, 3)."""
    rotvec = _as_float(rotvec)
    theta = np.linalg.norm(rotvec, axis=-1)[..., None, None]
    K = skew(rotvec)
    small = theta < 1e-6
    safe = np.where(small, 1.0, theta)
    # Taylor series below 1e-6 rad keeps full precision where sin(θ)/θ would cancel.
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + a * K + b * (K @ K)


def matrix_to_quat(R: np.ndarray, order: QuatOrder = QuatOrder.XYZW) -> np.ndarray:
    """Rotation matrix → unit quaternion with non-negative scalar part.

    Shepperd's method: picks the numerically largest of w, x, y, z, so it is exact near 180°.
    ``R``: (..., 3, 3) → (..., 4) in ``order``.
    """
    R = _as_float(R)
    m = R.reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    diag = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    pick = np.argmax(diag, axis=1)
    q: np.ndarray = np.empty((m.shape[0], 4))  # w x y z
    for case in range(4):
        sel = pick == case
        if not np.any(sel):
            continue
        r = m[sel]
        if case == 0:
            s = 2.0 * np.sqrt(1.0 + tr[sel])
            q[sel] = np.stack(
                [0.25 * s, (r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 1, 0] - r[:, 0, 1]) / s],
                1,
            )
        elif case == 1:
            s = 2.0 * np.sqrt(np.maximum(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2], 0.0))
            q[sel] = np.stack(
                [(r[:, 2, 1] - r[:, 1, 2]) / s, 0.25 * s, (r[:, 0, 1] + r[:, 1, 0]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s],
                1,
            )
        elif case == 2:
            s = 2.0 * np.sqrt(np.maximum(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2], 0.0))
            q[sel] = np.stack(
                [(r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 0, 1] + r[:, 1, 0]) / s, 0.25 * s, (r[:, 1, 2] + r[:, 2, 1]) / s],
                1,
            )
        else:
            s = 2.0 * np.sqrt(np.maximum(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1], 0.0))
            q[sel] = np.stack(
                [(r[:, 1, 0] - r[:, 0, 1]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s, (r[:, 1, 2] + r[:, 2, 1]) / s, 0.25 * s],
                1,
            )
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0
    q = q.reshape(R.shape[:-2] + (4,))
    return q if order is QuatOrder.WXYZ else q[..., [1, 2, 3, 0]]


def quat_to_matrix(q: np.ndarray, order: QuatOrder = QuatOrder.XYZW) -> np.ndarray:
    """Quaternion (any non-zero norm; it is normalised) → rotation matrix.

    ``q``: (..., 4) in ``order`` → (..., 3, 3).
    """
    q = _as_float(q)
    if order is QuatOrder.XYZW:
        x, y, z, w = np.moveaxis(q, -1, 0)
    else:
        w, x, y, z = np.moveaxis(q, -1, 0)
    n = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation matrix → rotation vector (angle in [0, π]). ``R``: (..., 3, 3) → (..., 3).

    Goes through the quaternion, which stays accurate at 0 and at π where the
    trace-and-skew formula loses all precision.
    """
    q = matrix_to_quat(R, QuatOrder.WXYZ)
    w = q[..., 0]
    xyz = q[..., 1:]
    s = np.linalg.norm(xyz, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-12
    # angle/s → 2/w as s → 0 (w ≥ 0, so w ≈ 1 there).
    scale = np.where(small, 2.0 / np.where(w == 0, 1.0, w), angle / np.where(small, 1.0, s))
    return xyz * scale[..., None]


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle of a rotation in radians, in [0, π]. ``R``: (..., 3, 3) → (...)."""
    return np.linalg.norm(matrix_to_rotvec(R), axis=-1)


def orthonormality_error(R: np.ndarray) -> np.ndarray:
    """Largest entry of ``|R Rᵀ − I|`` plus ``|det R − 1|``. ``R``: (..., 3, 3) → (...)."""
    R = _as_float(R)
    eye = np.eye(3)
    dev = np.abs(R @ np.swapaxes(R, -1, -2) - eye).max(axis=(-1, -2))
    return dev + np.abs(np.linalg.det(R) - 1.0)


def is_rotation(R: np.ndarray, tol: float = ORTHONORMAL_TOL) -> np.ndarray:
    """True where ``R`` is orthonormal with determinant +1 within ``tol``."""
    return orthonormality_error(R) <= tol


def project_to_rotation(R: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (SVD), used to clean rotations read from text with few digits."""
    U, _, Vt = np.linalg.svd(_as_float(R))
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


_AXIS = {"x": 0, "y": 1, "z": 2}


def _parse_seq(seq: str) -> tuple[int, int, int, float]:
    seq = seq.lower()
    if len(seq) != 3 or set(seq) != {"x", "y", "z"}:
        raise ValueError(f"Euler sequence must be a permutation of 'xyz', got {seq!r}")
    i, j, k = (_AXIS[c] for c in seq)
    parity = 1.0 if (j - i) % 3 == 1 else -1.0  # +1 for cyclic xyz/yzx/zxy
    return i, j, k, parity


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(angle), np.zeros_like(angle)
    if axis == 0:
        rows = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == 1:
        rows = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        rows = [[c, -s, z], [s, c, z], [z, z, o]]
    return np.stack([np.stack(r, -1) for r in rows], -2)


def euler_to_matrix(angles: np.ndarray, seq: str = "zyx") -> np.ndarray:
    """Intrinsic Tait–Bryan angles → rotation: ``R = R_a(α) · R_b(β) · R_c(γ)`` for ``seq = "abc"``.

    ``angles``: (..., 3) radians in the order of ``seq`` → (..., 3, 3).
    ``"zyx"`` is yaw–pitch–roll for a z-up body frame; for KITTI camera axes
    (y down) heading is about y, so use ``"yxz"`` to keep heading as the first angle.
    """
    i, j, k, _ = _parse_seq(seq)
    angles = _as_float(angles)
    return _axis_rotation(i, angles[..., 0]) @ _axis_rotation(j, angles[..., 1]) @ _axis_rotation(k, angles[..., 2])


def matrix_to_euler(R: np.ndarray, seq: str = "zyx") -> np.ndarray:
    """Inverse of :func:`euler_to_matrix`. ``R``: (..., 3, 3) → (..., 3) radians.

    The first and last angles come from ``atan2`` and cover the full (−π, π]: a heading of
    120° stays 120° (a naive ``asin`` decomposition folds it back to 60°). The middle angle
    lies in [−π/2, π/2]; at gimbal lock (|β| = 90°) the last angle is set to 0.
    """
    i, j, k, e = _parse_seq(seq)
    R = _as_float(R)
    sin_b = np.clip(e * R[..., i, k], -1.0, 1.0)
    b = np.arcsin(sin_b)
    cos_b = np.sqrt(np.maximum(1.0 - sin_b**2, 0.0))
    locked = cos_b < 1e-9
    a = np.arctan2(-e * R[..., j, k], R[..., k, k])
    c = np.arctan2(-e * R[..., i, j], R[..., i, i])
    a_locked = np.arctan2(e * R[..., k, j], R[..., j, j])
    a = np.where(locked, a_locked, a)
    c = np.where(locked, 0.0, c)
    return np.stack([a, b, c], -1)


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Stack rotation (..., 3, 3) and translation (..., 3) into (..., 4, 4)."""
    R, t = _as_float(R), _as_float(t)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Closed-form SE(3) inverse. ``T``: (..., 4, 4) → (..., 4, 4)."""
    T = _as_float(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_pose(Rt, -(Rt @ T[..., :3, 3:4])[..., 0])


def pose_to_6dof(T: np.ndarray) -> np.ndarray:
    """(..., 4, 4) → (..., 6) ``[tx, ty, tz, rx, ry, rz]``."""
    T = _as_float(T)
    return np.concatenate([T[..., :3, 3], matrix_to_rotvec(T[..., :3, :3])], -1)


def pose_from_6dof(v: np.ndarray) -> np.ndarray:
    """(..., 6) ``[tx, ty, tz, rx, ry, rz]`` → (..., 4, 4)."""
    v = _as_float(v)
    return make_pose(rotvec_to_matrix(v[..., 3:]), v[..., :3])


def relative_poses(poses: np.ndarray) -> np.ndarray:
    """``T_t⁻¹ · T_{t+1}`` for each consecutive pair. (N, 4, 4) → (N−1, 4, 4)."""
    poses = _as_float(poses)
    return invert_pose(poses[:-1]) @ poses[1:]


def relative_motion_6dof(poses: np.ndarray) -> np.ndarray:
    """Relative motion of every pair as 6-DoF vectors. (N, 4, 4) → (N−1, 6)."""
    return pose_to_6dof(relative_poses(poses))


def compose_relative(relative: np.ndarray, first: np.ndarray | None = None) -> np.ndarray:
    """Rebuild a trajectory by right-multiplying relative motions.

    ``relative``: (M, 4, 4) or (M, 6); ``first``: the start pose (4, 4), identity by default.
    Returns (M+1, 4, 4).
    """
    relative = _as_float(relative)
    if relative.ndim == 2 and relative.shape[-1] == 6:
        relative = pose_from_6dof(relative)
    out = np.empty((relative.shape[0] + 1, 4, 4))
    out[0] = np.eye(4) if first is None else _as_float(first)
    for i, step in enumerate(relative):
        out[i + 1] = out[i] @ step
    return out


def path_lengths(poses: np.ndarray) -> np.ndarray:
    """Cumulative distance travelled along a trajectory. (N, 4, 4) → (N,), starts at 0."""
    p = _as_float(poses)[:, :3, 3]
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(step)])
