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

Rotation conversions (matrix, quaternion, rotation vector, Euler angles) are scipy's
:class:`scipy.spatial.transform.Rotation`; the SE(3) helpers are thin numpy over them.
"""

from __future__ import annotations

import warnings
from enum import Enum

import numpy as np
from scipy.spatial.transform import Rotation

#: Default tolerance for ``R·Rᵀ = I`` checks. KITTI ground truth is orthonormal to ~1e-6;
#: estimates written with 6 significant digits drift to ~1e-5.
ORTHONORMAL_TOL = 1e-3


class QuatOrder(str, Enum):
    """Component order of a quaternion on disk."""

    XYZW = "xyzw"  # TUM RGB-D, ROS, AirSim recordings
    WXYZ = "wxyz"  # EuRoC MAV, Eigen's coefficient constructor


def _as_float(a) -> np.ndarray:
    # writeable and C-ordered: scipy's Cython conversions refuse a read-only buffer (a memory-mapped
    # or frozen array), and copy only where the input is neither
    return np.require(a, dtype=np.float64, requirements=["C", "W"])


# Conversions go through scipy's Rotation, whose Cython backend takes one flat batch: inputs are
# reshaped to (n, 3, 3) / (n, 4) / (n, 3) and the leading dimensions restored afterwards (more than
# one leading dimension would select scipy's slower pure-array backend).
#
# Matrices are taken as given (Markley's quaternion-from-matrix, then normalised), as pairvo always
# did: by default, recent scipy first replaces a matrix that is not orthonormal to 1e-12 by its SVD
# projection, which moves pairvo's numbers (by up to 5e-8 in a quaternion on KITTI 00, whose
# rotations deviate by up to 1.3e-6), raises on NaN or det <= 0, and makes one call ~5x slower.
# Rotations read from files are checked against ORTHONORMAL_TOL where they are read (trajectory_io).
# (``assume_valid``: scipy >= 1.17, pyproject's floor, so every install gives the same numbers.)
_AS_GIVEN = {"assume_valid": True}


def _rotation_from_matrix(R: np.ndarray) -> Rotation:
    return Rotation.from_matrix(R.reshape(-1, 3, 3), **_AS_GIVEN)


def rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rotation vector (axis × angle, radians) → matrix. ``rotvec``: (..., 3) → (..., 3, 3)."""
    rotvec = _as_float(rotvec)
    return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(rotvec.shape[:-1] + (3, 3))


def matrix_to_quat(R: np.ndarray, order: QuatOrder = QuatOrder.XYZW) -> np.ndarray:
    """Rotation matrix → unit quaternion with non-negative scalar part.

    The largest of w, x, y, z is solved for first (Shepperd / Markley), so it is exact near 180°.
    At exactly 180° (w = 0) that largest component is the positive one.
    ``R``: (..., 3, 3) → (..., 4) in ``order``.
    """
    R = _as_float(R)
    q = _rotation_from_matrix(R).as_quat()  # x y z w
    # Not as_quat(canonical=True), which at w = 0 makes the first non-zero of x, y, z positive instead.
    q[q[:, 3] < 0] *= -1.0
    q = q.reshape(R.shape[:-2] + (4,))
    return q if order is QuatOrder.XYZW else q[..., [3, 0, 1, 2]]


def quat_to_matrix(q: np.ndarray, order: QuatOrder = QuatOrder.XYZW) -> np.ndarray:
    """Quaternion (any non-zero norm; it is normalised) → rotation matrix.

    ``q``: (..., 4) in ``order`` → (..., 3, 3). A zero (or NaN) quaternion raises ``ValueError``.
    """
    q = _as_float(q)
    xyzw = q if order is QuatOrder.XYZW else q[..., [1, 2, 3, 0]]
    return Rotation.from_quat(xyzw.reshape(-1, 4)).as_matrix().reshape(q.shape[:-1] + (3, 3))


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation matrix → rotation vector (angle in [0, π]). ``R``: (..., 3, 3) → (..., 3).

    Goes through the quaternion, which stays accurate at 0 and at π where the
    trace-and-skew formula loses all precision.
    """
    R = _as_float(R)
    rot = _rotation_from_matrix(R)
    rotvec = rot.as_rotvec()
    # At exactly 180° (w = 0) scipy makes the first non-zero component positive; keep the sign of
    # matrix_to_quat (its largest component positive), as pairvo always did.
    q = rot.as_quat()
    at_pi = q[:, 3] == 0
    if at_pi.any():
        xyz = q[at_pi, :3]
        rotvec[at_pi] = xyz * (np.pi / np.linalg.norm(xyz, axis=1, keepdims=True))
    return rotvec.reshape(R.shape[:-2] + (3,))


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle of a rotation in radians, in [0, π]. ``R``: (..., 3, 3) → (...)."""
    R = _as_float(R)
    return _rotation_from_matrix(R).magnitude().reshape(R.shape[:-2])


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


def _intrinsic(seq: str) -> str:
    """``"zyx"`` → scipy's ``"ZYX"`` (upper case: intrinsic, about the rotated axes)."""
    if len(seq) != 3 or set(seq.lower()) != {"x", "y", "z"}:
        raise ValueError(f"Euler sequence must be a permutation of 'xyz', got {seq!r}")
    return seq.upper()


def euler_to_matrix(angles: np.ndarray, seq: str = "zyx") -> np.ndarray:
    """Intrinsic Tait–Bryan angles → rotation: ``R = R_a(α) · R_b(β) · R_c(γ)`` for ``seq = "abc"``.

    ``angles``: (..., 3) radians in the order of ``seq`` → (..., 3, 3).
    ``"zyx"`` is yaw–pitch–roll for a z-up body frame; for KITTI camera axes
    (y down) heading is about y, so use ``"yxz"`` to keep heading as the first angle.
    """
    seq = _intrinsic(seq)
    angles = _as_float(angles)
    return Rotation.from_euler(seq, angles.reshape(-1, 3)).as_matrix().reshape(angles.shape[:-1] + (3, 3))


def matrix_to_euler(R: np.ndarray, seq: str = "zyx") -> np.ndarray:
    """Inverse of :func:`euler_to_matrix`. ``R``: (..., 3, 3) → (..., 3) radians.

    The first and last angles cover the full [−π, π]: a heading of 120° stays 120° (a naive
    ``asin`` decomposition folds it back to 60°). The middle angle lies in [−π/2, π/2]; at
    gimbal lock (|β| within ~1e-7 rad of 90°) the last angle is set to 0, silently.
    """
    seq = _intrinsic(seq)
    R = _as_float(R)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Gimbal lock detected", UserWarning)
        angles = _rotation_from_matrix(R).as_euler(seq)
    return angles.reshape(R.shape[:-2] + (3,))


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
