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


Decomposition = tuple[int, np.ndarray, np.ndarray]  # (count, R (3, 3), t (3,)) of one of E's four poses


def _decompositions(E: np.ndarray, x0: np.ndarray, x1: np.ndarray, max_dist: float = 50.0) -> list[Decomposition]:
    """E's (3, 3) four decompositions (R, ±t) with their counts for the matches x0, x1 (N, 2,
    normalised): the matches in front of both cameras, closer than ``max_dist`` baselines
    (farther points say nothing about the sign: OpenCV's recoverPose uses the same 50)."""
    R1, R2, t = cv2.decomposeEssentialMat(E)
    t = t.ravel()
    hyps = []
    for R, tt in ((R1, t), (R1, -t), (R2, t), (R2, -t)):
        z0, z1 = triangulate_depths(R, tt, x0, x1)
        hyps.append((int(((z0 > 0) & (z1 > 0) & (z0 < max_dist) & (z1 < max_dist)).sum()), R, tt))
    return hyps


def _choose_decomposition(
    hyps: list[Decomposition], prior_t: np.ndarray | None = None, prior_margin: float = 0.2
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """(count, R, t, R_by_count, t_by_count, prior_used) of the decomposition chosen among
    :func:`_decompositions`' ``hyps``. Without ``prior_t`` the highest count wins; with it ((3,)
    unit, the previous pair's direction), the decomposition whose t is closest to it wins among
    those within ``prior_margin`` (a fraction) of the highest count. ``R_by_count``,
    ``t_by_count``: the highest count's, whatever the prior; ``prior_used``: the prior changed the choice."""
    best = max(range(4), key=lambda i: (hyps[i][0], -i))  # first of equal counts, as before
    chosen = best
    if prior_t is not None:
        floor = max((1.0 - prior_margin) * hyps[best][0], 5)
        near = [i for i in range(4) if hyps[i][0] >= floor]
        if near:
            chosen = max(near, key=lambda i: (float(hyps[i][2] @ prior_t), hyps[i][0], -i))
    count, R, tt = hyps[chosen]
    return count, R, tt, hyps[best][1], hyps[best][2], chosen != best


@dataclass
class EssentialFit:
    """E (3, 3), R (3, 3), t (3,) unit with X1 = R·X0 + t, ``inliers`` (N,) bool (epipolar).
    ``R_by_count``, ``t_by_count``: the cheirality count's decomposition (differs from R, t when
    ``dir_prior``: the motion prior chose another one)."""

    E: np.ndarray
    R: np.ndarray
    t: np.ndarray
    inliers: np.ndarray
    R_by_count: np.ndarray | None = None
    t_by_count: np.ndarray | None = None
    dir_prior: bool = False


def essential_ransac(
    u0: np.ndarray,
    u1: np.ndarray,
    K: np.ndarray,
    seed: int,
    method: EssentialMethod = EssentialMethod.MAGSAC,
    threshold_px: float = 1.0,
    confidence: float = 0.999,
    max_iters: int = 1000,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Robust essential matrix (3, 3) and its epipolar inliers (N,) bool of pixel matches u0, u1
    (N, 2): ``cv2.findEssentialMat`` with ``method``, ``threshold_px``, ``confidence`` and
    ``max_iters``, OpenCV's RNG seeded with ``seed`` (OpenCV 5's estimator keeps its own fixed
    generator: the same E for any seed). None when it finds none or asserts (e.g. ``solvePoly``
    on degenerate input)."""
    if len(u0) < 5:
        return None
    # OpenCV 5's USAC estimators read a non-contiguous camera matrix (P[:, :3] of a projection
    # matrix) wrongly and find no E at all, where RANSAC reads it right
    K = np.ascontiguousarray(K, np.float64)
    cv2.setRNGSeed(int(seed))
    try:
        E, mask = cv2.findEssentialMat(
            u0, u1, K, method=method.cv_flag, prob=confidence, threshold=threshold_px, maxIters=max_iters
        )
    except cv2.error:
        return None
    if E is None or E.shape[0] < 3 or mask is None or not np.all(np.isfinite(E)):
        return None
    return E[:3], mask.ravel() > 0


def essential_poses(
    E: np.ndarray,
    inliers: np.ndarray,
    u0: np.ndarray,
    u1: np.ndarray,
    K: np.ndarray,
    priors: tuple[np.ndarray | None, ...],
    max_vote: int = 300,
    prior_margin: float = 0.2,
) -> list[EssentialFit | None]:
    """The pose of E (3, 3) with epipolar ``inliers`` (N,) of u0, u1 (N, 2) under each of
    ``priors`` (a direction (3,) or None), from one triangulation: the decomposition voted by
    the first ``max_vote`` inliers (best-ranked: a vote, not an estimate), with the motion prior
    as :func:`_choose_decomposition`. None where fewer than 5 inliers lie in front of both cameras
    (no parallax: no pose)."""
    Ki = np.linalg.inv(K)
    # inliers: the epipolar mask (the cheirality vote only picks the decomposition; it must not
    # drop the distant points that pin the rotation best)
    sel = np.nonzero(inliers)[0][:max_vote]
    x0, x1 = (homogeneous(u0[sel]) @ Ki.T)[:, :2], (homogeneous(u1[sel]) @ Ki.T)[:, :2]
    try:
        hyps = _decompositions(E, x0, x1)
    except cv2.error:
        return [None] * len(priors)
    unit = lambda v: v / max(np.linalg.norm(v), 1e-12)  # noqa: E731
    fits: list[EssentialFit | None] = []
    for prior_t in priors:
        good, R, t, R_count, t_count, used = _choose_decomposition(hyps, prior_t, prior_margin)
        ok = good >= 5 and np.all(np.isfinite(R)) and np.all(np.isfinite(t))
        fits.append(EssentialFit(E, R, unit(t), inliers, R_count, unit(t_count), used) if ok else None)
    return fits


def essential_pose(
    E: np.ndarray,
    inliers: np.ndarray,
    u0: np.ndarray,
    u1: np.ndarray,
    K: np.ndarray,
    max_vote: int = 300,
    prior_t: np.ndarray | None = None,
    prior_margin: float = 0.2,
) -> EssentialFit | None:
    """The pose of E (3, 3) with epipolar ``inliers`` (N,) of u0, u1 (N, 2) under the motion
    prior ``prior_t``: :func:`essential_poses` for one prior."""
    return essential_poses(E, inliers, u0, u1, K, (prior_t,), max_vote, prior_margin)[0]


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
    prior_t: np.ndarray | None = None,
    prior_margin: float = 0.2,
) -> EssentialFit | None:
    """Robust essential matrix and pose from pixel matches u0, u1 (N, 2), best-ranked first:
    :func:`essential_ransac` then :func:`essential_pose` (as ``cv2.recoverPose``, which
    triangulates every point). None when degenerate."""
    found = essential_ransac(u0, u1, K, seed, method, threshold_px, confidence, max_iters)
    if found is None:
        return None
    return essential_pose(found[0], found[1], u0, u1, K, max_vote, prior_t, prior_margin)


@dataclass
class RotationFit:
    """The rotation-only model u1 ≈ π(K R K⁻¹ u0): R (3, 3) in E's convention (X1 = R·X0, no t),
    ``inliers`` (N,) bool and ``residual_px`` (N,) |u1 − π(K R K⁻¹ u0)| for every match."""

    R: np.ndarray
    inliers: np.ndarray
    residual_px: np.ndarray


def bearings(u: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N, 3) unit rays K⁻¹·(u, v, 1) of pixels u (N, 2)."""
    b = homogeneous(u) @ np.linalg.inv(K).T
    return b / np.linalg.norm(b, axis=1, keepdims=True)


def rotation_from_rays(b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """The least-squares rotation R (3, 3) of b1 ≈ R·b0, unit rays (..., N, 3) each (Kabsch: the
    orthogonal Procrustes solution, a proper rotation); batched over leading axes."""
    U, _, Vt = np.linalg.svd(np.swapaxes(b1, -1, -2) @ b0)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.zeros(d.shape + (3, 3))
    D[..., 0, 0], D[..., 1, 1], D[..., 2, 2] = 1.0, 1.0, np.where(d == 0, 1.0, d)
    return U @ D @ Vt


def fit_rotation(
    u0: np.ndarray,
    u1: np.ndarray,
    K: np.ndarray,
    seed: int,
    threshold_px: float = 2.0,
    samples: int = 64,
    sample_from: int = 300,
    refits: int = 2,
) -> RotationFit | None:
    """The rotation-only model of matches u0, u1 (N, 2), best-ranked first: RANSAC with the
    two-ray minimal solver (``samples`` pairs drawn from the first ``sample_from`` matches with a
    numpy RNG seeded by ``seed``; the most of those matches with a transfer residual below
    ``threshold_px`` wins; 64 samples miss an all-inlier pair with probability 1e-8 at half
    inliers), then ``refits`` rounds of the least-squares rotation of the current inliers' rays. A
    3-dof model fitted directly: R from a homography (8 dof) projected onto SO(3) is biased when
    the matches cover a small part of the image. None with fewer than 3 inliers."""
    n = len(u0)
    if n < 3:
        return None
    b0, b1 = bearings(u0, K), bearings(u1, K)
    rng = np.random.default_rng(int(seed))
    pick = rng.integers(0, min(n, sample_from), (samples, 2))  # PROSAC-like: from the best-ranked
    pick = pick[pick[:, 0] != pick[:, 1]]
    if not len(pick):
        return None
    Rs = rotation_from_rays(b0[pick], b1[pick])  # (S, 3, 3)
    # the hypotheses' transfer residuals: rays rotated and projected; a ray turned behind the camera
    # (z ≤ 0) is no inlier. Scored on the first ``sample_from`` matches: a vote, not an estimate
    head = min(n, sample_from)
    q = b0[:head] @ Rs.transpose(0, 2, 1)  # (S, head, 3)
    z = q[..., 2]
    front = z > 1e-9
    z = np.where(front, z, 1.0)
    du = K[0, 0] * q[..., 0] / z + K[0, 1] * q[..., 1] / z + K[0, 2] - u1[:head, 0]
    dv = K[1, 1] * q[..., 1] / z + K[1, 2] - u1[:head, 1]
    counts = (front & (du * du + dv * dv < threshold_px**2)).sum(1)
    R = Rs[int(np.argmax(counts))]  # first of the best counts: deterministic
    for _ in range(refits + 1):
        inliers = np.linalg.norm(u1 - derotate(u0, R, K), axis=1) < threshold_px
        if inliers.sum() < 3:
            return None
        R = rotation_from_rays(b0[inliers], b1[inliers])
    residual = np.linalg.norm(u1 - derotate(u0, R, K), axis=1)
    return RotationFit(R, residual < threshold_px, residual)


def gric_rotation_vs_essential(
    sampson: np.ndarray, rot_residual_px: np.ndarray, sigma_px: float
) -> tuple[float, np.ndarray]:
    """Torr's GRIC (geometric robust information criterion, Torr 1998) of the essential matrix
    against the rotation-only model over N matches: (GRIC_E − GRIC_R) / n and the (N,) mask of
    the n matches it counts. Positive: the rotation explains the matches at least as well once
    each model is charged for its dimension, i.e. the translation is not observed.

    GRIC = Σ min(e²/σ², λ₃(r − d)) + λ₁·d·n + λ₂·k with r = 4 (a match is a point in 4-D),
    λ₁ = ln 4, λ₂ = ln 4n, λ₃ = 2; E: d = 3, k = 5, e = its Sampson distance ``sampson`` (N,) px;
    rotation: d = 2, k = 3, e² = |u1 − π(K R K⁻¹ u0)|² / 2 (the transfer residual
    ``rot_residual_px`` (N,) split over both images). ``sigma_px``: the per-coordinate noise.
    Matches that fit neither model (beyond both caps: mismatches, moving objects) say nothing
    about which model is right and are not counted."""
    eE = np.square(sampson) / sigma_px**2
    eR = 0.5 * np.square(rot_residual_px) / sigma_px**2
    counted = np.isfinite(eE) & np.isfinite(eR) & ((eE < 2.0) | (eR < 4.0))
    n = int(counted.sum())
    if n == 0:
        return float("nan"), counted
    lam1, lam2 = np.log(4.0), np.log(4.0 * n)
    gric_e = float(np.minimum(eE[counted], 2.0).sum()) + lam1 * 3 * n + lam2 * 5
    gric_r = float(np.minimum(eR[counted], 4.0).sum()) + lam1 * 2 * n + lam2 * 3
    return (gric_e - gric_r) / n, counted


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


def _signed_sampson_batch(E: np.ndarray, h0: np.ndarray, h1: np.ndarray, f: float) -> np.ndarray:
    """Signed Sampson errors (B, N) in pixels under a batch of essential matrices E (B, 3, 3) of the
    homogeneous normalised matches h0, h1 (N, 3)."""
    Ex0 = h0 @ np.swapaxes(E, 1, 2)  # (B, N, 3)
    Etx1 = h1 @ E
    num = (h1[None] * Ex0).sum(-1)
    den = Ex0[..., 0] ** 2 + Ex0[..., 1] ** 2 + Etx1[..., 0] ** 2 + Etx1[..., 1] ** 2
    return f * num / np.sqrt(np.maximum(den, 1e-24))


def _skew_batch(v: np.ndarray) -> np.ndarray:
    """[v]× (B, 3, 3) of vectors v (B, 3)."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two (3,) vectors, in ``np.cross``'s arithmetic without its general-axis overhead."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _perpendicular_basis(t: np.ndarray) -> np.ndarray:
    """Two unit vectors (2, 3) perpendicular to the unit vector t (3,) and to each other."""
    a = np.eye(3)[int(np.argmin(np.abs(t)))]
    b1 = _cross(t, a)
    b1 /= np.linalg.norm(b1)
    return np.stack([b1, _cross(t, b1)])


def _small_rotations(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (B, 3, 3) of rotation vectors w (B, 3) (Rodrigues; exact at any angle).
    :func:`pairvo.core.geometry.rotvec_to_matrix` gives the same through SciPy at about 0.1 ms a call,
    which :func:`refine_pose`'s dozen calls a pair cannot afford."""
    theta = np.linalg.norm(w, axis=1)[:, None, None]
    W = _skew_batch(w)
    safe = np.where(theta < 1e-12, 1.0, theta)
    a = np.where(theta < 1e-12, 1.0, np.sin(safe) / safe)
    b = np.where(theta < 1e-12, 0.5, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3)[None] + a * W + b * (W @ W)


def _moved_poses(
    R: np.ndarray, t: np.ndarray, basis: np.ndarray, deltas: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pose R (3, 3), t (3,) unit moved by ``deltas`` (B, 5): a rotation vector applied on the
    left (3) and a step of the direction along ``basis`` (2, 3), perpendicular to t → R (B, 3, 3),
    t (B, 3) unit, E (B, 3, 3)."""
    Rs = _small_rotations(deltas[:, :3]) @ R
    ts = t[None, :] + deltas[:, 3:] @ basis
    ts /= np.linalg.norm(ts, axis=1, keepdims=True)
    return Rs, ts, _skew_batch(ts) @ Rs


#: [e_k]× for k = x, y, z: the derivatives of a rotation at the identity
_GENERATORS = _skew_batch(np.eye(3))
#: the multiples of each reweighted Gauss-Newton step :func:`refine_pose` tries (one batch)
STEP_LENGTHS = np.array([0.5, 1.0, 2.0, 4.0, 8.0])


def refine_pose(
    R: np.ndarray,
    t: np.ndarray,
    x0: np.ndarray,
    x1: np.ndarray,
    f: float,
    scale: float = 1.0,
    min_scale_px: float = 0.05,
    iters: int = 5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pose R (3, 3), t (3,) unit (X1 = R·X0 + t) refined on the inliers x0 → x1 (N, 2,
    normalised; ``f`` the focal length, px): iteratively reweighted Gauss-Newton on their signed
    Sampson errors with Cauchy weights ``1 / (1 + (r / c)²)``, over the rotation and the direction
    (5 parameters), at most ``iters`` steps. ``c`` is ``scale`` × the inliers' robust error σ
    (1.4826 × median |r| under the given pose), at least ``min_scale_px``: a loss about as wide as
    the inliers' own noise, so that the inliers whose error is several times the rest's count far
    less than they do in the estimator's fit (on rendered streets, 3.6 % of the PSC inliers lie 3 px
    or more from where their true depth puts them, along their epipolar line, and cost most of the
    rotation error: ``benchmarks/README.md``, "Where the rotation error sits"). Each step is tried at
    :data:`STEP_LENGTHS` times its length and the best kept where it lowers the Cauchy cost. For
    Gaussian noise this loss is less efficient than a least-squares fit (synthetic pairs: rotation
    error 1.1-1.3× MAGSAC's); it pays where the errors have heavy tails, as rendered and real
    matches do (``features/README.md``, "Pose refinement"). → (R, t, E)."""
    R, t = np.asarray(R, np.float64), np.asarray(t, np.float64) / np.linalg.norm(t)
    h0, h1 = homogeneous(np.asarray(x0, np.float64)), homogeneous(np.asarray(x1, np.float64))
    E = _skew_batch(t[None])[0] @ R
    if len(h0) < 8:
        return R, t, E
    r = _signed_sampson_batch(E[None], h0, h1, f)[0]
    c = max(min_scale_px, scale * 1.4826 * float(np.median(np.abs(r))))

    def cost(res: np.ndarray) -> np.ndarray:
        return np.log1p((res / c) ** 2).sum(-1)

    current = float(cost(r))
    for _ in range(iters):
        basis = _perpendicular_basis(t)
        # ∂E/∂δ: rotation [t]×[e_k]×R (k = x, y, z), direction [b_j]×R; Sampson's denominator held
        G = np.concatenate([_skew_batch(t[None])[0] @ _GENERATORS @ R, _skew_batch(basis) @ R])
        Ex0 = h0 @ E.T
        Etx1 = h1 @ E
        den = np.sqrt(np.maximum(Ex0[:, 0] ** 2 + Ex0[:, 1] ** 2 + Etx1[:, 0] ** 2 + Etx1[:, 1] ** 2, 1e-24))
        J = f * ((h0 @ np.swapaxes(G, 1, 2)) * h1[None]).sum(-1).T / den[:, None]  # (N, 5)
        JtW = J.T * (1.0 / (1.0 + (r / c) ** 2))
        H = JtW @ J
        try:
            step = -np.linalg.solve(H + 1e-9 * np.trace(H) * np.eye(5), JtW @ r)
        except np.linalg.LinAlgError:  # no information in the points (e.g. all at one pixel)
            break
        if not np.isfinite(step).all():
            break
        # the reweighted step undershoots along the flat yaw-sideways valley: try it stretched too
        Rm, tm, Em = _moved_poses(R, t, basis, STEP_LENGTHS[:, None] * step[None, :])
        res = _signed_sampson_batch(Em, h0, h1, f)
        costs = cost(res)
        best = int(np.argmin(costs))
        if not costs[best] < current:
            break
        gain = current - float(costs[best])
        R, t, E, r, current = Rm[best], tm[best], Em[best], res[best], float(costs[best])
        if gain < 1e-6 * current:
            break
    return R, t, E
