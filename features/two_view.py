"""Two-view geometry of pixel matches: the essential matrix (robust and linear), its pose,
epipolar and Sampson distances, triangulated depths, and the pure-rotation model.

Conventions: ``u0``, ``u1`` (N, 2) pixels in frames 0 and 1; ``x0``, ``x1`` (N, 2) normalised
camera coordinates K⁻¹·(u, v, 1); ``K`` (3, 3); the motion is ``X1 = R·X0 + t`` (camera-0 point
in camera-1 axes) with ``t`` (3,) unit. All arrays are float64.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import cv2
import numpy as np

from core.geometry import project_to_rotation


class EssentialMethod(str, Enum):
    """Robust estimator behind ``cv2.findEssentialMat`` (all are RANSAC variants)."""

    RANSAC = "ransac"  # classic RANSAC (Fischler & Bolles), five-point minimal solver
    MAGSAC = "magsac"  # USAC MAGSAC++: threshold-free scoring, more accurate rotation
    USAC_ACCURATE = "usac_accurate"

    @property
    def cv_flag(self) -> int:
        return {
            EssentialMethod.RANSAC: cv2.RANSAC,
            EssentialMethod.MAGSAC: cv2.USAC_MAGSAC,
            EssentialMethod.USAC_ACCURATE: cv2.USAC_ACCURATE,
        }[self]


def homogeneous(p: np.ndarray) -> np.ndarray:
    """(N, 2) points → (N, 3) with a trailing 1."""
    return np.concatenate([p, np.ones((len(p), 1))], 1)


def signed_epipolar_px(E: np.ndarray, x0: np.ndarray, x1: np.ndarray, f: float) -> np.ndarray:
    """Signed distance (N,) in pixels of x1 to the epipolar line E·x0; x0, x1 (N, 2) normalised."""
    l = homogeneous(x0) @ E.T
    return f * np.einsum("ij,ij->i", homogeneous(x1), l) / np.maximum(np.hypot(l[:, 0], l[:, 1]), 1e-12)


def sampson_px(E: np.ndarray, x0: np.ndarray, x1: np.ndarray, f: float) -> np.ndarray:
    """Absolute Sampson error (N,) in pixels; x0, x1 (N, 2) normalised coordinates."""
    h0, h1 = homogeneous(x0), homogeneous(x1)
    Ex0, Etx1 = h0 @ E.T, h1 @ E
    num = np.einsum("ij,ij->i", h1, Ex0)
    den = Ex0[:, 0] ** 2 + Ex0[:, 1] ** 2 + Etx1[:, 0] ** 2 + Etx1[:, 1] ** 2
    return f * np.abs(num) / np.sqrt(np.maximum(den, 1e-24))


def triangulate_depths(R: np.ndarray, t: np.ndarray, x0: np.ndarray, x1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depths z0, z1 (N,) of normalised matches x0, x1 (N, 2) in both cameras, for the motion
    R (3, 3), t (3,) (X1 = R X0 + t; lengths in units of |t|): the least-squares z0, z1 of
    z1·x̃1 = z0·R x̃0 + t (midpoint triangulation, closed form per point). A negative depth is
    behind that camera. ±inf-free: rays that are parallel (no parallax) get a depth of 1e12
    along the ray's sign."""
    a = homogeneous(x0) @ R.T  # R x̃0
    b = homogeneous(x1)
    aa, bb, ab = np.einsum("ij,ij->i", a, a), np.einsum("ij,ij->i", b, b), np.einsum("ij,ij->i", a, b)
    at, bt = a @ t, b @ t
    det = aa * bb - ab * ab  # 0 when the two rays are parallel
    safe = np.where(np.abs(det) < 1e-18, 1e-18, det)
    z0 = (ab * bt - bb * at) / safe
    z1 = (aa * bt - ab * at) / safe
    return np.clip(z0, -1e12, 1e12), np.clip(z1, -1e12, 1e12)


def _pose_from_essential(
    E: np.ndarray, x0: np.ndarray, x1: np.ndarray, max_dist: float = 50.0
) -> tuple[int, np.ndarray, np.ndarray]:
    """(count, R, t) of the decomposition of E (3, 3) that puts most of the inlier matches x0, x1
    (N, 2, normalised) in front of both cameras, closer than ``max_dist`` baselines (farther
    points say nothing about the sign: OpenCV's recoverPose uses the same 50). t is unit."""
    R1, R2, t = cv2.decomposeEssentialMat(E)
    t = t.ravel()
    best = (-1, R1, t)
    for R, tt in ((R1, t), (R1, -t), (R2, t), (R2, -t)):
        z0, z1 = triangulate_depths(R, tt, x0, x1)
        count = int(((z0 > 0) & (z1 > 0) & (z0 < max_dist) & (z1 < max_dist)).sum())
        if count > best[0]:
            best = (count, R, tt)
    return best


@dataclass
class EssentialFit:
    """E (3, 3), R (3, 3), t (3,) unit with X1 = R·X0 + t, ``inliers`` (N,) bool (epipolar)."""

    E: np.ndarray
    R: np.ndarray
    t: np.ndarray
    inliers: np.ndarray


def fit_essential(
    u0: np.ndarray,
    u1: np.ndarray,
    K: np.ndarray,
    seed: int,
    method: EssentialMethod = EssentialMethod.MAGSAC,
    threshold_px: float = 1.0,
    confidence: float = 0.999,
    max_iters: int = 1000,
    max_vote: int = 300,
) -> EssentialFit | None:
    """Robust essential matrix from pixel matches u0, u1 (N, 2), best-ranked first. None when degenerate.

    ``method`` with inlier ``threshold_px`` (epipolar error, px), ``confidence`` and ``max_iters``
    drive ``cv2.findEssentialMat``, whose RNG is seeded with ``seed``. R, t: the decomposition of
    E with the most of the first ``max_vote`` inliers in front of both cameras (as
    ``cv2.recoverPose``, which triangulates every point). OpenCV assertions on degenerate input
    (e.g. ``solvePoly``) are caught and give None."""
    if len(u0) < 5:
        return None
    cv2.setRNGSeed(int(seed))
    try:
        E, mask = cv2.findEssentialMat(
            u0, u1, K, method=method.cv_flag, prob=confidence, threshold=threshold_px, maxIters=max_iters
        )
        if E is None or E.shape[0] < 3 or mask is None or not np.all(np.isfinite(E)):
            return None
        E = E[:3]
        # inliers: the epipolar mask (the cheirality vote below only picks the decomposition;
        # it must not drop the distant points that pin the rotation best)
        inl = mask.ravel() > 0
        Ki = np.linalg.inv(K)
        sel = np.nonzero(inl)[0][:max_vote]  # best-ranked inliers: a vote, not an estimate
        x0, x1 = (homogeneous(u0[sel]) @ Ki.T)[:, :2], (homogeneous(u1[sel]) @ Ki.T)[:, :2]
        good, R, t = _pose_from_essential(E, x0, x1)
    except cv2.error:
        return None
    if good < 5 or not np.all(np.isfinite(R)) or not np.all(np.isfinite(t)):
        return None
    return EssentialFit(E, R, t / max(np.linalg.norm(t), 1e-12), inl)


def rotation_only(
    u0: np.ndarray, u1: np.ndarray, K: np.ndarray, seed: int, max_points: int = 300
) -> tuple[np.ndarray, float] | None:
    """Best pure-rotation model: R (3, 3) from the RANSAC homography H ≈ K R K⁻¹ projected onto
    SO(3), and the median pixel residual of u1 against π(K R K⁻¹ u0). None when no homography.
    Only the first ``max_points`` (best-ranked) matches are used: a test, not an estimate."""
    u0, u1 = u0[:max_points], u1[:max_points]
    cv2.setRNGSeed(int(seed))
    try:
        H, _ = cv2.findHomography(u0, u1, cv2.RANSAC, 2.0)
    except cv2.error:
        return None
    if H is None or not np.all(np.isfinite(H)):
        return None
    Ki = np.linalg.inv(K)
    M = Ki @ H @ K
    det = np.linalg.det(M)
    if abs(det) < 1e-12:
        return None
    R = project_to_rotation(M / np.cbrt(det))
    return R, float(np.median(np.linalg.norm(u1 - derotate(u0, R, K), axis=1)))


def derotate(u0: np.ndarray, R: np.ndarray, K: np.ndarray) -> np.ndarray:
    """π(K R K⁻¹ u0): where the pixels u0 (N, 2) would move under the rotation R alone."""
    p = homogeneous(u0) @ (K @ R @ np.linalg.inv(K)).T
    return p[:, :2] / np.where(np.abs(p[:, 2:]) < 1e-12, 1e-12, p[:, 2:])


def eight_point_design(x0: np.ndarray, x1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows A (N, 9) of the eight-point system ``vec(F)·(x1 ⊗ x0) = 0`` for normalised matches
    x0, x1 (N, 2), in Hartley-scaled coordinates, and the two scaling transforms T0, T1 (3, 3)
    (E = T1ᵀ F T0). Rows add up: the normal matrix of a subset is the sum of its rows' AᵢᵀAᵢ."""
    h0, h1 = homogeneous(x0), homogeneous(x1)

    def scaling(h):
        c = h[:, :2].mean(0)
        s = np.sqrt(2.0) / max(float(np.linalg.norm(h[:, :2] - c, axis=1).mean()), 1e-12)
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])

    T0, T1 = scaling(h0), scaling(h1)
    a, b = h0 @ T0.T, h1 @ T1.T
    return (b[:, :, None] * a[:, None, :]).reshape(len(a), 9), T0, T1


def essential_from_normal(M: np.ndarray, T0: np.ndarray, T1: np.ndarray) -> np.ndarray:
    """E (3, 3) from the normal matrix M = AᵀA (9, 9) of the eight-point system
    (:func:`eight_point_design`): its smallest eigenvector (the least-squares solution),
    de-normalised with T0, T1 (3, 3), singular values forced to (1, 1, 0). E's sign is arbitrary."""
    F = np.linalg.eigh(M)[1][:, 0].reshape(3, 3)
    U, _, Vt = np.linalg.svd(T1.T @ F @ T0)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def essential_linear(x0: np.ndarray, x1: np.ndarray) -> np.ndarray | None:
    """Least-squares essential matrix (3, 3) of ≥ 8 normalised matches x0, x1 (N, 2) (eight-point
    algorithm with Hartley scaling, singular values forced to (1, 1, 0)); None if too few."""
    if len(x0) < 8:
        return None
    A, T0, T1 = eight_point_design(x0, x1)
    return essential_from_normal(A.T @ A, T0, T1)
