"""PSC-RANSAC: essential-matrix RANSAC, then density-peak clustering of the match displacements.

Our reconstruction of the method of seed paper 001 (after Ma et al.), whose thresholds are not
published; every parameter and the reason for its value is in ``features/README.md``.

1. **RANSAC** on the essential matrix (OpenCV, seeded); R, t from its decomposition by cheirality.
2. **Rotation stage**: density-peak clustering (Rodriguez & Laio, Science 2014) of the raw pixel
   displacements ``u1 − u0`` of the RANSAC inliers. Under a rotation-dominated motion every
   static point moves by about the same offset, so mismatches that slipped through RANSAC are
   *isolated* (low density ρ, high distance δ to any denser point) and are rejected. Run only
   when the motion is rotation-dominated (under forward motion raw offsets spread with depth).
3. **Translation stage**: the flow is de-rotated with the RANSAC rotation,
   ``f = u1 − π(K R K⁻¹ u0)``, leaving the translational flow whose length shrinks with depth.
   Points are clustered on (position, de-rotated flow): a surface or a rigid object at one depth
   forms one cluster, a false match is isolated in it or sits in a cluster's halo.
4. **Cluster consensus**: a cluster is rejected when its motion disagrees with the epipolar
   geometry as a group — the mean *signed* distance of its points to their epipolar lines is
   significantly non-zero (an independently moving object that passed the per-point RANSAC
   threshold still shifts all its points to one side), or most of its points triangulate
   behind a camera. Halo and isolated points are rejected.
5. **Support stage** (ours): a RANSAC ground plane through the triangulated inliers of the lower
   rows; a cluster below the horizon whose lowest points float above it (oncoming, seen too
   near) or sink under it (followed, seen too far) is an object moving along the line of sight
   (two-view consistent, seen at the wrong depth) and is rejected.
6. The essential matrix is re-estimated from the PSC inliers (same estimator, same seed).

All arrays are float64 inside; ``N`` is the number of putative matches.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import cv2
import numpy as np
from scipy.spatial import cKDTree

from core.errors import ConfigError
from core.geometry import project_to_rotation


class EssentialMethod(str, Enum):
    """Robust estimator behind ``cv2.findEssentialMat`` (all are RANSAC variants)."""

    RANSAC = "ransac"          # classic RANSAC (Fischler & Bolles), five-point minimal solver
    MAGSAC = "magsac"          # USAC MAGSAC++: threshold-free scoring, more accurate rotation
    USAC_ACCURATE = "usac_accurate"

    @property
    def cv_flag(self) -> int:
        return {EssentialMethod.RANSAC: cv2.RANSAC, EssentialMethod.MAGSAC: cv2.USAC_MAGSAC,
                EssentialMethod.USAC_ACCURATE: cv2.USAC_ACCURATE}[self]


class PairStatus(str, Enum):
    """What happened to one frame pair. Only ``OK`` has an essential-matrix pose;
    ``PURE_ROTATION`` has a rotation (from the homography) and no translation direction."""

    OK = "ok"
    TOO_FEW_MATCHES = "too_few_matches"   # fewer than ``min_matches`` putative matches
    NO_MOTION = "no_motion"               # median flow below ``min_flow_px``: nothing to estimate
    PURE_ROTATION = "pure_rotation"       # no parallax: translation direction unobservable
    DEGENERATE = "degenerate"             # the estimator failed (OpenCV assertion, no solution)
    TOO_FEW_INLIERS = "too_few_inliers"   # fewer than ``min_inliers`` survive RANSAC / PSC
    UNREADABLE_FRAME = "unreadable_frame" # one of the two images could not be decoded
    FRAME_SIZE_MISMATCH = "frame_size_mismatch"  # one of the two images differs in size from the sequence's first


@dataclass(frozen=True)
class PscConfig:
    """Geometry and PSC parameters (one preset section ``psc:``); see features/README.md."""

    method: EssentialMethod = EssentialMethod.MAGSAC
    threshold_px: float = 1.0       # RANSAC inlier threshold on the epipolar (Sampson) error, px
    confidence: float = 0.999       # RANSAC confidence
    max_iters: int = 1000           # RANSAC iteration cap
    min_matches: int = 8            # below: too_few_matches (the 8-point minimum of a 2-view pose)
    min_inliers: int = 8            # below: too_few_inliers
    min_flow_px: float = 0.5        # median |u1 − u0| below: no_motion
    min_parallax_px: float = 0.7    # median residual of the best pure-rotation model below: pure_rotation
    enabled: bool = True            # False: plain RANSAC (psc_inlier = ransac_inlier), the baseline
    dc_quantile: float = 0.02       # d_c = this quantile of pairwise distances (Rodriguez & Laio: 1–2 %)
    center_delta: float = 5.0       # centre / isolated: δ ≥ center_delta · d_c
    center_rho_quantile: float = 0.5  # centre when also ρ ≥ this quantile of ρ
    isolated_rho: float = 0.1       # isolated when δ is high and ρ < isolated_rho (≈ no neighbour within d_c)
    reject_halo: bool = False       # translation stage: also reject halo points (ρ below the border density)
    flow_scale: float = 0.5         # translation stage: weight of log inverse depth against position (image widths)
    min_cluster: int = 8            # clusters smaller than this are not tested (kept)
    bias_z: float = 6.0             # cluster rejected when |mean signed epipolar distance| > bias_z · SE
    bias_px: float = 0.5            # ... and > bias_px pixels
    max_points: int = 500           # DPC on the best-ranked max_points; the rest join their nearest clustered point
    ground_support: bool = True     # support stage: reject clusters floating above the fitted ground plane
    support_float: float = 0.36     # ... when their lowest decile is higher than this × the camera's height above it
    support_min_points: int = 5     # clusters smaller than this are not support-tested
    support_sink: float = 0.15      # ... or sinks below −max(this, sink_k·σ_ground) camera heights (0: off)
    support_sink_k: float = 4.0     # σ_ground: robust spread of the plane inliers' heights
    ground_tol: float = 0.05        # ground-plane RANSAC inlier band, × the camera's height above the plane
    ground_max_tilt_deg: float = 20.0  # the plane's normal within this of the camera's down axis
    ground_min_points: int = 12     # fewer ground candidates or plane inliers: no plane, no support test
    ground_rows: float = 0.2        # candidates: rows below horizon + this × (bottom − horizon)

    def __post_init__(self):
        object.__setattr__(self, "method", EssentialMethod(self.method))
        if self.threshold_px <= 0 or not 0 < self.confidence < 1:
            raise ConfigError("psc.threshold_px must be > 0 and psc.confidence in (0, 1)")
        if self.min_matches < 5 or self.min_inliers < 5:
            raise ConfigError("psc.min_matches and psc.min_inliers must be >= 5 (five-point solver)")
        if self.support_float <= 0 or self.support_sink < 0 or self.ground_tol <= 0 or not 0 <= self.ground_rows < 1:
            raise ConfigError("psc.support_float and psc.ground_tol must be > 0, psc.support_sink >= 0 and "
                              "psc.ground_rows in [0, 1)")
        if self.ground_min_points < 3 or self.support_min_points < 1:
            raise ConfigError("psc.ground_min_points must be >= 3 and psc.support_min_points >= 1")
        if not 0 < self.dc_quantile < 0.5:
            raise ConfigError(f"psc.dc_quantile must be in (0, 0.5), got {self.dc_quantile}")


@dataclass
class DensityPeaks:
    """Density-peak clustering of N points. ``labels`` (N,) int32, −1 for isolated points;
    ``rho``, ``delta`` (N,) float64; ``halo`` (N,) bool; ``dc`` the cut-off distance."""

    labels: np.ndarray
    rho: np.ndarray
    delta: np.ndarray
    halo: np.ndarray
    dc: float

    @property
    def n_clusters(self) -> int:
        return int(self.labels.max()) + 1 if len(self.labels) else 0


def _pair_dist(X: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances (P,) of the row pairs X[a], X[b] (one formula everywhere: exact ties)."""
    return np.sqrt(np.square(X[a] - X[b]).sum(1))


def density_peaks(X: np.ndarray, dc_quantile: float = 0.02, center_delta: float = 2.0,
                  center_rho_quantile: float = 0.5, isolated_rho: float = 0.5) -> DensityPeaks:
    """Rodriguez & Laio (2014) clustering of X (N, D), in O(N log N + q·N²) with a k-d tree.

    d_c = the ``dc_quantile`` quantile of the N(N−1)/2 pairwise distances (exact order statistic);
    ρ_i = #{j ≠ i : d_ij ≤ d_c} (R&L's cut-off kernel: with q = 2 % a point has 0.02·N
    neighbours on average); δ_i = distance to the nearest point of higher density, ties in ρ
    broken by index (max distance for the densest). Centres: δ ≥ center_delta·d_c and
    ρ ≥ quantile(ρ, center_rho_quantile); points with high δ and ρ < isolated_rho (no neighbour
    within d_c) are isolated (label −1). Every other point takes the label of its nearest
    denser point. Halo: ρ below its cluster's border density (the highest mean ρ of two points
    of different clusters closer than d_c). Deterministic.

    Only the pairs closer than d_c are enumerated (query_pairs); δ comes from the k nearest
    neighbours, with an exact scan over the denser points for the few points (local maxima)
    whose k neighbours hold no denser one. Same result as the O(N²) definition (tested)."""
    X = np.ascontiguousarray(X, np.float64)
    n = len(X)
    if n == 0:
        z = np.zeros(0)
        return DensityPeaks(np.zeros(0, np.int32), z, z, np.zeros(0, bool), 0.0)
    if n == 1:
        return DensityPeaks(np.zeros(1, np.int32), np.zeros(1), np.zeros(1), np.zeros(1, bool), 1.0)
    tree = cKDTree(X)
    m = int(dc_quantile * (n * n - n - 1)) // 2   # index into the sorted unique pair distances
    k = min(n - 1, max(16, int(1.5 * dc_quantile * n) + 2))
    _, nn = tree.query(X, k=k + 1)                 # includes the point itself (never "denser" than itself)
    rows = np.repeat(np.arange(n), nn.shape[1])
    cols = nn.ravel()
    okp = rows < cols
    dk = _pair_dist(X, rows[okp], cols[okp])
    # the m-th smallest of a subset of the pairs bounds the m-th smallest of all pairs from above
    if len(dk) > m:
        r_up = float(np.partition(dk, m)[m]) * (1 + 1e-9) + 1e-300
        pairs = tree.query_pairs(r_up, output_type="ndarray")
    else:
        pairs = np.stack(np.triu_indices(n, 1), 1)
    pa_, pb_ = pairs[:, 0], pairs[:, 1]
    pd_ = _pair_dist(X, pa_, pb_)
    dc = max(float(np.partition(pd_, m)[m]), 1e-9)
    close = pd_ <= dc
    rho = (np.bincount(pa_[close], minlength=n) + np.bincount(pb_[close], minlength=n)).astype(np.float64)
    order = np.lexsort((np.arange(n), -rho))           # decreasing density, ties by index
    rank = np.empty(n, np.int64)
    rank[order] = np.arange(n)
    # δ from the k neighbours: the closest one of lower rank, ties in distance by rank
    dnn = np.sqrt(np.square(X[nn] - X[:, None, :]).sum(-1))
    denser = rank[nn] < rank[:, None]
    key = np.where(denser, dnn, np.inf)
    best_d = key.min(1)
    cand_rank = np.where(denser & (key == best_d[:, None]), rank[nn], n)
    nneigh = order[np.minimum(cand_rank.min(1), n - 1)]
    delta = best_d.copy()
    # points whose k neighbours hold no denser one, or whose best one ties the k-th distance
    # (a point outside the list could tie it): exact scan over all denser points
    unsure = ~np.isfinite(best_d) | ((best_d >= dnn.max(1)) & (nn.shape[1] < n))
    unsure[order[0]] = False
    for i in np.nonzero(unsure)[0]:
        cand = order[: rank[i]]
        d = _pair_dist(X, np.full(len(cand), i), cand)
        j = int(np.argmin(d))                          # first minimum = lowest rank
        delta[i], nneigh[i] = d[j], cand[j]
    top = order[0]
    delta[top] = float(_pair_dist(X, np.full(n, top), np.arange(n)).max())
    nneigh[top] = top
    high_delta = delta >= center_delta * dc
    dense = rho >= np.quantile(rho, center_rho_quantile)
    center = high_delta & dense
    center[top] = True
    isolated = high_delta & (rho < isolated_rho) & ~center
    labels = np.full(n, -1, np.int32)
    next_label = 0
    for i in order:                                    # decreasing density: parents are labelled first
        if center[i]:
            labels[i] = next_label
            next_label += 1
        elif not isolated[i]:
            labels[i] = labels[nneigh[i]]
    halo = np.zeros(n, bool)
    if next_label > 1:
        a, b = pa_[pd_ < dc], pb_[pd_ < dc]
        la, lb = labels[a], labels[b]
        sel = (la != lb) & (la >= 0) & (lb >= 0)
        if sel.any():
            a, b = a[sel], b[sel]
            mean_rho = 0.5 * (rho[a] + rho[b])
            rho_b = np.zeros(next_label)
            np.maximum.at(rho_b, labels[a], mean_rho)
            np.maximum.at(rho_b, labels[b], mean_rho)
            halo = (labels >= 0) & (rho < rho_b[np.maximum(labels, 0)])
    return DensityPeaks(labels, rho, delta, halo, dc)


def _cluster_capped(X: np.ndarray, conf: PscConfig) -> DensityPeaks:
    """DPC on the first ``max_points`` rows (best-ranked matches); the rest join their nearest one."""
    n = len(X)
    if n <= conf.max_points:
        return density_peaks(X, conf.dc_quantile, conf.center_delta, conf.center_rho_quantile, conf.isolated_rho)
    head = density_peaks(X[: conf.max_points], conf.dc_quantile, conf.center_delta, conf.center_rho_quantile,
                         conf.isolated_rho)
    tail = X[conf.max_points:]
    dist, nearest = cKDTree(X[: conf.max_points]).query(tail, k=1)
    return DensityPeaks(np.concatenate([head.labels, head.labels[nearest]]),
                        np.concatenate([head.rho, head.rho[nearest]]),
                        np.concatenate([head.delta, dist]),
                        np.concatenate([head.halo, head.halo[nearest]]), head.dc)


def _homog(p: np.ndarray) -> np.ndarray:
    return np.concatenate([p, np.ones((len(p), 1))], 1)


def signed_epipolar_px(E: np.ndarray, x0: np.ndarray, x1: np.ndarray, f: float) -> np.ndarray:
    """Signed distance (N,) in pixels of x1 to the epipolar line E·x0; x0, x1 (N, 2) normalised."""
    l = _homog(x0) @ E.T
    return f * np.einsum("ij,ij->i", _homog(x1), l) / np.maximum(np.hypot(l[:, 0], l[:, 1]), 1e-12)


def sampson_px(E: np.ndarray, x0: np.ndarray, x1: np.ndarray, f: float) -> np.ndarray:
    """Absolute Sampson error (N,) in pixels; x0, x1 (N, 2) normalised coordinates."""
    h0, h1 = _homog(x0), _homog(x1)
    Ex0, Etx1 = h0 @ E.T, h1 @ E
    num = np.einsum("ij,ij->i", h1, Ex0)
    den = Ex0[:, 0] ** 2 + Ex0[:, 1] ** 2 + Etx1[:, 0] ** 2 + Etx1[:, 1] ** 2
    return f * np.abs(num) / np.sqrt(np.maximum(den, 1e-24))


def _depths(R: np.ndarray, t: np.ndarray, x0: np.ndarray, x1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depths (N,) of normalised matches x0, x1 (N, 2) in both cameras (X1 = R X0 + t): the
    least-squares z0, z1 of z1·x̃1 = z0·R x̃0 + t (midpoint triangulation, closed form per point).
    ±inf-free: rays that are parallel (no parallax) get a depth of 1e12 along the ray's sign."""
    a = _homog(x0) @ R.T                                # R x̃0
    b = _homog(x1)
    aa, bb, ab = np.einsum("ij,ij->i", a, a), np.einsum("ij,ij->i", b, b), np.einsum("ij,ij->i", a, b)
    at, bt = a @ t, b @ t
    det = aa * bb - ab * ab                             # 0 when the two rays are parallel
    safe = np.where(np.abs(det) < 1e-18, 1e-18, det)
    z0 = (ab * bt - bb * at) / safe
    z1 = (aa * bt - ab * at) / safe
    return np.clip(z0, -1e12, 1e12), np.clip(z1, -1e12, 1e12)


def _pose_from_essential(E: np.ndarray, x0: np.ndarray, x1: np.ndarray, max_dist: float = 50.0
                         ) -> tuple[int, np.ndarray, np.ndarray]:
    """(count, R, t) of the decomposition of E (3, 3) that puts most of the inlier matches x0, x1
    (N, 2, normalised) in front of both cameras, closer than ``max_dist`` baselines (farther
    points say nothing about the sign: OpenCV's recoverPose uses the same 50). t is unit."""
    R1, R2, t = cv2.decomposeEssentialMat(E)
    t = t.ravel()
    best = (-1, R1, t)
    for R, tt in ((R1, t), (R1, -t), (R2, t), (R2, -t)):
        z0, z1 = _depths(R, tt, x0, x1)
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


def fit_essential(u0: np.ndarray, u1: np.ndarray, K: np.ndarray, conf: PscConfig, seed: int,
                  max_vote: int = 300) -> EssentialFit | None:
    """Robust essential matrix from pixel matches u0, u1 (N, 2). None when degenerate.

    R, t: the decomposition of E with the most of the first ``max_vote`` inliers in front of
    both cameras (as ``cv2.recoverPose``, which triangulates every point). OpenCV assertions on
    degenerate input (e.g. ``solvePoly``) are caught and give None."""
    if len(u0) < 5:
        return None
    cv2.setRNGSeed(int(seed))
    try:
        E, mask = cv2.findEssentialMat(u0, u1, K, method=conf.method.cv_flag, prob=conf.confidence,
                                       threshold=conf.threshold_px, maxIters=conf.max_iters)
        if E is None or E.shape[0] < 3 or mask is None or not np.all(np.isfinite(E)):
            return None
        E = E[:3]
        # inliers: the epipolar mask (the cheirality vote below only picks the decomposition;
        # it must not drop the distant points that pin the rotation best)
        inl = mask.ravel() > 0
        Ki = np.linalg.inv(K)
        sel = np.nonzero(inl)[0][:max_vote]             # best-ranked inliers: a vote, not an estimate
        x0, x1 = (_homog(u0[sel]) @ Ki.T)[:, :2], (_homog(u1[sel]) @ Ki.T)[:, :2]
        good, R, t = _pose_from_essential(E, x0, x1)
    except cv2.error:
        return None
    if good < 5 or not np.all(np.isfinite(R)) or not np.all(np.isfinite(t)):
        return None
    return EssentialFit(E, R, t / max(np.linalg.norm(t), 1e-12), inl)


def rotation_only(u0: np.ndarray, u1: np.ndarray, K: np.ndarray, seed: int,
                  max_points: int = 300) -> tuple[np.ndarray, float] | None:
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
    p = _homog(u0) @ (K @ R @ np.linalg.inv(K)).T
    return p[:, :2] / np.where(np.abs(p[:, 2:]) < 1e-12, 1e-12, p[:, 2:])


@dataclass
class PscResult:
    """Per-match outcome (N,) and the final pose.

    ``ransac_inlier``, ``psc_inlier`` bool; ``rot_cluster`` (rotation stage) and ``cluster``
    (translation stage) int16, −1 for isolated/halo/not clustered; ``sampson`` float32 px under
    the final E. ``fit``: the pose from the PSC inliers (None when the status is not OK);
    ``ransac_fit``: the pose from plain RANSAC; ``rotation``: R of a PURE_ROTATION pair."""

    status: PairStatus
    ransac_inlier: np.ndarray
    psc_inlier: np.ndarray
    rot_cluster: np.ndarray
    cluster: np.ndarray
    sampson: np.ndarray
    n_clusters: int = 0
    n_rejected_clusters: int = 0
    fit: EssentialFit | None = None
    ransac_fit: EssentialFit | None = None
    rotation: np.ndarray | None = None
    ground_plane: "GroundPlane | None" = None


def _design_matrix(x0: np.ndarray, x1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows (N, 9) of the eight-point system ``vec(F)·(x1 ⊗ x0) = 0`` in Hartley-normalised
    coordinates, and the two normalising transforms T0, T1 (3, 3) (E = T1ᵀ F T0)."""
    h0, h1 = _homog(x0), _homog(x1)

    def scaling(h):
        c = h[:, :2].mean(0)
        s = np.sqrt(2.0) / max(float(np.linalg.norm(h[:, :2] - c, axis=1).mean()), 1e-12)
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])

    T0, T1 = scaling(h0), scaling(h1)
    a, b = h0 @ T0.T, h1 @ T1.T
    return (b[:, :, None] * a[:, None, :]).reshape(len(a), 9), T0, T1


def _essential_from_normal(M: np.ndarray, T0: np.ndarray, T1: np.ndarray) -> np.ndarray:
    """E (3, 3) from the normal matrix M = AᵀA (9, 9) of the eight-point system: its smallest
    eigenvector (the least-squares solution), de-normalised, singular values forced to (1, 1, 0)."""
    F = np.linalg.eigh(M)[1][:, 0].reshape(3, 3)
    U, _, Vt = np.linalg.svd(T1.T @ F @ T0)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def essential_linear(x0: np.ndarray, x1: np.ndarray) -> np.ndarray | None:
    """Least-squares essential matrix (3, 3) of ≥ 8 normalised matches x0, x1 (N, 2) (eight-point
    algorithm with Hartley scaling, singular values forced to (1, 1, 0)); None if too few."""
    if len(x0) < 8:
        return None
    A, T0, T1 = _design_matrix(x0, x1)
    return _essential_from_normal(A.T @ A, T0, T1)


def _log_inverse_depth(u1: np.ndarray, flow: np.ndarray, E: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N,) log(|f| / |u1 − e|), centred on its median: the de-rotated flow length over the
    distance to the epipole e of image 1, ∝ t_z / Z for static points (scale-free)."""
    e = np.linalg.svd(E.T)[2][-1]                      # left null vector: epipole in image 1
    e = K @ e
    if abs(e[2]) > 1e-9 * np.linalg.norm(e):
        r = np.linalg.norm(u1 - e[:2] / e[2], axis=1)
    else:                                              # epipole at infinity (sideways motion)
        r = np.ones(len(u1))
    q = np.log(np.maximum(np.linalg.norm(flow, axis=1), 1e-3) / np.maximum(r, 1.0))
    return q - np.median(q)


def _test_clusters(labels: np.ndarray, x0: np.ndarray, x1: np.ndarray, behind: np.ndarray, f: float,
                   conf: PscConfig, already: np.ndarray | None = None) -> np.ndarray:
    """(N,) bool: members of clusters whose motion disagrees with the epipolar geometry of the rest.

    Leave-one-cluster-out: E is refitted (linear, all points are RANSAC inliers) without the
    cluster, so that an object large enough to tilt the RANSAC solution cannot hide in it. The
    normal matrix of all points is built once and each cluster's rows are subtracted from it
    (the same least-squares solution as refitting on the rest, at O(81) per cluster).
    Dominant-motion assumption: a cluster holding half the points or more is the static world
    and is never tested, and failing clusters are rejected from the strongest failure down only
    while the rejected points, with those ``already`` (N,) rejected, stay under half of all (when
    every cluster "fails", as in a sharp turn whose linear refits are poorly conditioned, the
    static world is still the majority)."""
    bad = np.zeros(len(labels), bool)
    already = bad.copy() if already is None else already
    n_labels = int(labels.max()) + 1 if len(labels) else 0
    sizes = np.bincount(labels[labels >= 0], minlength=n_labels) if n_labels else np.zeros(0, np.int64)
    tested = [c for c in range(n_labels) if conf.min_cluster <= sizes[c] and 2 * sizes[c] < len(labels)
              and len(labels) - sizes[c] >= 8]
    if not tested:
        return bad
    A, T0, T1 = _design_matrix(x0, x1)
    M = A.T @ A
    failing = []   # (strength, cluster): strength > 1 means the cluster fails its test
    for c in tested:
        m = labels == c
        n = int(sizes[c])
        Ac = A[m]
        E = _essential_from_normal(M - Ac.T @ Ac, T0, T1)
        d = signed_epipolar_px(E, x0, x1, f)
        r = d[m]
        mean, se = abs(float(r.mean() - np.median(d[~m]))), float(r.std(ddof=1)) / np.sqrt(n)
        strength = max(min(mean / max(conf.bias_z * se, 1e-12), mean / max(conf.bias_px, 1e-12)), 2.0 * behind[m].mean())
        if strength > 1.0:
            failing.append((strength, c))
    budget = (len(labels) - 1) // 2 - int(already.sum())
    for _, c in sorted(failing, key=lambda sc: (-sc[0], sc[1])):
        m = (labels == c) & ~already
        if m.sum() <= budget:
            bad |= m
            budget -= int(m.sum())
    return bad


@dataclass
class GroundPlane:
    """The plane n·X = d (n (3,) unit, pointing down from the camera; d > 0 the camera's height
    above it in baselines) fitted to triangulated matches; ``inliers`` (M,) bool over the fit's input."""

    n: np.ndarray
    d: float
    inliers: np.ndarray
    spread: float = 0.0     # 1.4826 × MAD of the inliers' heights (camera heights): the ground's own noise

    def height(self, X: np.ndarray) -> np.ndarray:
        """(N,) height of points X (N, 3) above the plane, in units of the camera's height."""
        return 1.0 - (X @ self.n) / self.d


def fit_ground_plane(X: np.ndarray, conf: PscConfig, seed: int, iters: int = 64) -> GroundPlane | None:
    """RANSAC plane through candidate ground points X (M, 3) in camera-0 axes (y down): normal
    within ``ground_max_tilt_deg`` of +y, inlier band ``ground_tol`` × d, least-squares refit on
    the inliers. None with fewer than ``ground_min_points`` candidates or inliers. Deterministic
    for ``seed``."""
    finite = np.all(np.isfinite(X), 1)
    X_in, X = X, X[finite]
    if len(X) < conf.ground_min_points:
        return None
    rng = np.random.default_rng(seed)
    tri = rng.integers(0, len(X), (iters, 3))
    a, b, c = X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-12
    n = n / np.where(ok, norm, 1.0)[:, None]
    n *= np.where(n[:, 1] < 0, -1.0, 1.0)[:, None]     # point down (+y)
    d = np.einsum("ij,ij->i", n, a)
    ok &= (d > 0) & (n[:, 1] >= np.cos(np.radians(conf.ground_max_tilt_deg)))
    if not ok.any():
        return None
    resid = np.abs(X @ n[ok].T - d[ok])                 # (M, hypotheses)
    score = (resid < conf.ground_tol * d[ok]).sum(0)
    best = int(np.argmax(score))
    inl = resid[:, best] < conf.ground_tol * d[ok][best]
    if inl.sum() < conf.ground_min_points:
        return None
    P = X[inl]
    centre = P.mean(0)
    normal = np.linalg.svd(P - centre, full_matrices=False)[2][-1]
    normal = normal if normal[1] > 0 else -normal
    dist = float(normal @ centre)
    if dist <= 0:
        return None
    full = np.zeros(len(X_in), bool)             # over the caller's rows, non-finite ones excluded
    full[np.nonzero(finite)[0][inl]] = True
    hp = 1.0 - (P @ normal) / dist
    return GroundPlane(normal, dist, full, float(1.4826 * np.median(np.abs(hp - np.median(hp)))))


def _unsupported_clusters(labels: np.ndarray, X: np.ndarray, v0: np.ndarray, cy: float, plane: GroundPlane,
                       conf: PscConfig, already: np.ndarray) -> np.ndarray:
    """(N,) bool: members of clusters below the horizon (median row > cy) whose lowest decile
    floats more than ``support_float`` camera heights above the ground plane, or sinks below
    −max(``support_sink``, ``support_sink_k``·spread) under it (only on planes of at least
    2·``ground_min_points`` inliers). A static object stands on the ground; a vehicle or
    pedestrian moving along the line of sight is two-view consistent but seen at the wrong depth
    — oncoming ones too near (floating), followed slower ones too far (sinking). Obeys the same
    majority budget as :func:`_test_clusters`."""
    bad = np.zeros(len(labels), bool)
    h = plane.height(X)
    spread = plane.spread
    # the sink test needs a well-supported plane: a few-point plane (night) has no reliable spread
    sink_ok = conf.support_sink > 0 and int(plane.inliers.sum()) >= 2 * conf.ground_min_points
    budget = (len(labels) - 1) // 2 - int(already.sum())
    for c in range(int(labels.max()) + 1 if len(labels) else 0):
        m = (labels == c) & ~already
        if m.sum() < conf.support_min_points or np.median(v0[m]) <= cy:
            continue
        low = np.quantile(h[m], 0.1)
        sunk = sink_ok and low < -max(conf.support_sink, conf.support_sink_k * spread)
        if (low > conf.support_float or sunk) and m.sum() <= budget:
            bad |= m
            budget -= int(m.sum())
    return bad


def psc_ransac(u0: np.ndarray, u1: np.ndarray, K: np.ndarray, conf: PscConfig, seed: int = 0) -> PscResult:
    """Classify N pixel matches u0 → u1 (N, 2) and estimate the pose. Never raises on
    degenerate input: the status says what went wrong."""
    u0, u1 = np.asarray(u0, np.float64).reshape(-1, 2), np.asarray(u1, np.float64).reshape(-1, 2)
    n = len(u0)
    f = float(K[0, 0])
    none = np.zeros(n, bool)
    out = PscResult(PairStatus.OK, none.copy(), none.copy(), np.full(n, -1, np.int16), np.full(n, -1, np.int16),
                    np.full(n, np.nan, np.float32))
    if n < conf.min_matches:
        out.status = PairStatus.TOO_FEW_MATCHES
        return out
    if np.median(np.linalg.norm(u1 - u0, axis=1)) < conf.min_flow_px:
        out.status = PairStatus.NO_MOTION
        return out
    rot = rotation_only(u0, u1, K, seed)
    if rot is not None and rot[1] < conf.min_parallax_px:
        out.status, out.rotation = PairStatus.PURE_ROTATION, rot[0]
        return out
    fit = fit_essential(u0, u1, K, conf, seed)
    if fit is None:
        out.status = PairStatus.DEGENERATE
        return out
    out.ransac_fit = fit
    out.ransac_inlier = fit.inliers.copy()
    if fit.inliers.sum() < conf.min_inliers:
        out.status = PairStatus.TOO_FEW_INLIERS
        return out
    Ki = np.linalg.inv(K)
    x0, x1 = (_homog(u0) @ Ki.T)[:, :2], (_homog(u1) @ Ki.T)[:, :2]
    keep = fit.inliers.copy()
    if conf.enabled:
        idx = np.nonzero(fit.inliers)[0]
        rot_flow = derotate(u0[idx], fit.R, K)
        flow = u1[idx] - rot_flow                        # de-rotated (translational) flow
        rot_dominated = np.median(np.linalg.norm(rot_flow - u0[idx], axis=1)) > np.median(
            np.linalg.norm(flow, axis=1))
        # translation stage: position and inverse-depth proxy |f| / |u1 − e| (∝ t_z / Z)
        width = max(float(np.ptp(u0[:, 0])), 1.0)
        s2 = _cluster_capped(np.concatenate(
            [u0[idx] / width, conf.flow_scale * _log_inverse_depth(u1[idx], flow, fit.E, K)[:, None]], 1), conf)
        z0, z1 = _depths(fit.R, fit.t, x0[idx], x1[idx])
        behind = (z0 <= 0) | (z1 <= 0)
        bad = _test_clusters(s2.labels, x0[idx], x1[idx], behind, f, conf, already=s2.labels < 0)
        if rot_dominated:
            # rotation stage: raw displacements; all static points share about one offset. Under
            # forward motion raw offsets spread with depth and the stage means nothing: skipped
            s1 = _cluster_capped(u1[idx] - u0[idx], conf)
            bad |= (s1.labels < 0) | _test_clusters(s1.labels, x0[idx], x1[idx], behind, f, conf,
                                                    already=bad | (s2.labels < 0) | (s1.labels < 0))
            out.rot_cluster[idx] = s1.labels
        if conf.ground_support:
            # support stage: triangulated points (camera 0, unit baseline); ground candidates are
            # the lower rows below the horizon (``ground_rows``), in front of both cameras
            X = np.concatenate([x0[idx], np.ones((len(idx), 1))], 1) * z0[:, None]
            v = u0[idx, 1]
            h_img = float(np.ptp(u0[:, 1])) + 1.0
            cand = (v > K[1, 2] + conf.ground_rows * (h_img - K[1, 2])) & ~behind & (z0 < 1e3)
            plane = fit_ground_plane(X[cand], conf, seed)
            if plane is not None:
                out.ground_plane = plane
                bad |= _unsupported_clusters(s2.labels, X, v, float(K[1, 2]), plane, conf,
                                          already=bad | (s2.labels < 0))
        reject = (s2.labels < 0) | bad
        if conf.reject_halo:
            reject |= s2.halo
        keep[idx[reject]] = False
        out.cluster[idx] = np.where(s2.halo | (s2.labels < 0), -1, s2.labels)
        out.n_clusters = s2.n_clusters
        out.n_rejected_clusters = len(np.unique(s2.labels[bad & (s2.labels >= 0)]))
    out.psc_inlier = keep
    if keep.sum() < conf.min_inliers:
        out.status = PairStatus.TOO_FEW_INLIERS
        return out
    if conf.enabled:   # refit on the inliers even when PSC rejected none: cleaner than RANSAC's own model
        final = fit_essential(u0[keep], u1[keep], K, conf, seed)
        if final is None:
            out.status = PairStatus.DEGENERATE
            return out
        final = EssentialFit(final.E, final.R, final.t, keep.copy())   # the refit is for the pose only
    else:
        final = fit
    out.fit = final
    out.sampson = sampson_px(final.E, x0, x1, f).astype(np.float32)
    return out
