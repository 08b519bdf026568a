"""The road-plane scale cue: per pair, the road plane in units of the step length.

Monocular geometry gives each pair's rotation ``R`` and unit translation ``t`` (``X1 = R·X0 + t``,
so lengths are in units of the step). The road seen by the camera is a plane ``n·X = d``
(``n`` unit, pointing down from the camera; ``d`` the camera's height above it, in steps). A
camera ``h`` metres above the road has therefore moved ``h / d`` metres: the metric step is
``camera_height_m × inv_d``, where ``inv_d = 1 / d`` is what this module measures. The normal
gives the camera's pitch and roll over the road, so a camera that is not level is handled.

The fit works in inverse depth, where it is linear: a point on the plane ``m·X = 1``
(``m = n / d``) at normalised coordinates ``x̃ = (x, y, 1)`` has inverse depth ``s = m·x̃``,
and each match's own inverse depth follows from its two rays in closed form. A three-point
RANSAC over ``m`` (the normal within ``max_tilt_deg`` of the camera's down axis), scored by the
reprojection residual in pixels, then a weighted least-squares refit on the inliers (each
point weighted by how well its parallax measures its depth), gives ``m``.

Unlike the old per-point rule (every point below the horizon taken to lie on a level road),
a car, kerb, wall or bush beside the road does not fit the plane and is left out.

The same plane is also fitted, coarsely, inside PSC-RANSAC's support stage
(:func:`fit_ground_plane` → :class:`GroundPlane`, ``n·X = d``: ``n`` is :attr:`RoadPlane.normal`
and ``d`` is ``1 / inv_d``). That fit runs before the outlier rejection is done, on triangulated
points, with an inlier band in camera heights: it only asks whether a cluster stands on the
ground. The scale cue above runs on the final inliers and weighs each point by its parallax,
because its distance is the measurement. Two estimators of one plane, each tuned to its use.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np

from pairvo.core.config import Range, check_ranges
from pairvo.core.errors import FieldError
from pairvo.core.geometry import rotvec_to_matrix
from pairvo.core.stats import median

from .carried_scale import ROAD_SIGMA, CarriedScale, ScaleFilter, carried_scale
from .road_photometric import N_BINS, PHOTO_COLUMNS, photometric_curvature, photometric_step


@dataclass(frozen=True)
class RoadPlaneConfig:
    """The road-plane cue's parameters (one preset section ``road:``); see features/README.md."""

    enabled: bool = True
    min_y: float = 0.08  # candidates: normalised row y = Y/Z above this (≈ 4.6° below the axis)
    max_abs_x: Annotated[float, Range(gt=0)] = 0.5  # ... and |x| below this (the road ahead, not the roadside)
    #: the plane's normal within this of the camera's down axis
    max_tilt_deg: Annotated[float, Range(gt=0, lt=90)] = 15.0
    tol_px: Annotated[float, Range(gt=0)] = 0.75  # RANSAC inlier band: reprojection residual under the plane, px
    min_points: Annotated[int, Range(ge=3)] = 8  # fewer candidates or plane inliers: no plane
    #: RANSAC hypotheses (3 points each); with 128 a pair's plane moved with the draw (features/README.md)
    iters: Annotated[int, Range(ge=1)] = 1024
    refits: Annotated[int, Range(ge=0)] = 2  # inlier re-selection + weighted least-squares refits
    max_inv_d: Annotated[float, Range(gt=0)] = 2.0  # a step longer than 2 camera heights per pair is not a road fit
    # the photometric sweep of the road patch (pairvo.features.road_photometric); lengths in camera heights
    photo: bool = True
    photo_lateral: Annotated[float, Range(gt=0)] = 1.3  # |lateral offset| on the road under this (≈ 2.1 m at 1.65 m)
    photo_near: Annotated[float, Range(gt=0)] = 3.0  # ground distances from here ...
    photo_far: float = 13.0  # ... to here (≈ 5-21 m)
    photo_span: Annotated[float, Range(gt=0)] = 0.3  # the sweep: ± this in log step around the sparse plane's step ...
    photo_samples: Annotated[int, Range(ge=5)] = 15  # ... in this many candidates (4.4 % apart)
    photo_grid: Annotated[float, Range(gt=0)] = 0.0084  # pixel sampling, normalised units (3 px at f = 359 px)
    photo_blur: Annotated[float, Range(gt=0)] = 0.0028  # Gaussian blur σ, normalised units (1 px at f = 359 px)
    #: less the local mean over this × photo_blur (smooth light, headlights)
    photo_highpass: Annotated[float, Range(gt=1)] = 4.0
    photo_min_pixels: Annotated[int, Range(ge=10)] = 40  # a distance bin with fewer sampled pixels measures nothing
    #: keep the camera's own vehicle in view (a bonnet) out of the sweep (pairvo.features.body_mask)
    photo_body: bool = True

    def __post_init__(self):
        check_ranges(self)
        if not self.photo_near < self.photo_far:
            raise FieldError("photo_near", f"must be below photo_far ({self.photo_far}), got {self.photo_near}")


@dataclass
class RoadPlane:
    """A fitted road plane ``m·X = 1`` in camera-0 axes (y down), lengths in steps.

    ``inliers`` (N,) bool over the caller's matches; ``n_candidates``: matches in the road region;
    ``spread``: 1.4826 × MAD of the inliers' relative depth residual (0.05 = 5 % of their depth)."""

    m: np.ndarray
    inliers: np.ndarray
    n_candidates: int
    spread: float
    #: weighted moments of the inliers, ``A = Σ w² x̃x̃ᵀ`` (3, 3) and ``b = Σ w² s x̃`` (3,): with them
    #: the plane's distance can be refitted for any other normal (:func:`inv_d_for_normal`)
    A: np.ndarray | None = None
    b: np.ndarray | None = None

    @property
    def inv_d(self) -> float:
        """The step length in units of the camera's height above the road."""
        return float(np.linalg.norm(self.m))

    @property
    def normal(self) -> np.ndarray:
        """(3,) unit normal, pointing down from the camera."""
        return self.m / np.linalg.norm(self.m)


def inverse_depths(x0: np.ndarray, x1: np.ndarray, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse depth in camera 0 of each match, in 1 / step, and its pixel sensitivity.

    ``x0``, ``x1`` (N, 2) normalised coordinates; ``R`` (3, 3), ``t`` (3,) with ``X1 = R·X0 + t``,
    or one pose per match: ``R`` (N, 3, 3), ``t`` (N, 3).
    Returns ``s`` (N,) — the least-squares ``s`` of ``x̃1 ∝ R·x̃0 + s·t`` — and ``g`` (N,), the
    change of the reprojection in normalised units per unit ``s`` (0 at the epipole: no depth).
    """
    t = np.broadcast_to(t, (len(x0), 3))
    a = np.einsum("nij,nj->ni", np.broadcast_to(R, (len(x0), 3, 3)), np.c_[x0, np.ones(len(x0))])  # R x̃0
    u, v = x1[:, 0], x1[:, 1]
    ax, ay = t[:, 0] - u * t[:, 2], t[:, 1] - v * t[:, 2]
    bx, by = u * a[:, 2] - a[:, 0], v * a[:, 2] - a[:, 1]
    den = ax * ax + ay * ay
    s = (ax * bx + ay * by) / np.maximum(den, 1e-24)
    g = np.sqrt(den) / np.maximum(np.abs(a[:, 2] + t[:, 2] * s), 1e-6)
    return s, g


def distinct_triples(rng: np.random.Generator, k: int, n: int) -> np.ndarray:
    """(n, 3) int64: n draws of three distinct indices of ``range(k)`` (k ≥ 3), each triple
    uniform over the ordered triples. One draw per column from the shrinking ranges k, k − 1,
    k − 2, each shifted past the indices already taken (in increasing order): a RANSAC sampler
    at a fraction of the cost of ``rng.choice(k, 3, replace=False)`` n times."""
    r = rng.integers(0, [k, k - 1, k - 2], (n, 3))
    a = r[:, 0]
    b = r[:, 1] + (r[:, 1] >= a)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    c = r[:, 2]
    c = c + (c >= lo)
    c = c + (c >= hi)
    return np.stack([a, b, c], 1)


def fit_road_plane(
    x0: np.ndarray, x1: np.ndarray, R: np.ndarray, t: np.ndarray, f: float, conf: RoadPlaneConfig, seed: int = 0
) -> RoadPlane | None:
    """Fit the road plane to matches ``x0 → x1`` (N, 2, normalised; pass the PSC inliers).

    ``R``, ``t``: the pair's pose (``X1 = R·X0 + t``, ``t`` unit); ``f``: focal length in pixels
    (residuals are in pixels). None when the road region has fewer than ``min_points`` matches
    or no plane within the tilt prior gets that many inliers. Deterministic for ``seed``.
    """
    x0, x1 = np.asarray(x0, np.float64).reshape(-1, 2), np.asarray(x1, np.float64).reshape(-1, 2)
    n = len(x0)
    if n == 0 or not conf.enabled:
        return None
    s, g = inverse_depths(x0, x1, np.asarray(R, np.float64), np.asarray(t, np.float64))
    cand = (x0[:, 1] > conf.min_y) & (np.abs(x0[:, 0]) < conf.max_abs_x) & np.isfinite(s) & (s > 0) & (g > 0)
    idx = np.nonzero(cand)[0]
    if len(idx) < conf.min_points:
        return None
    P = np.c_[x0[idx], np.ones(len(idx))]  # x̃0 of the candidates (K, 3)
    sc, w = s[idx], f * g[idx]  # pixels per unit of inverse depth
    rng = np.random.default_rng(seed)
    tri = distinct_triples(rng, len(idx), conf.iters)
    A = P[tri]  # (H, 3, 3)
    ok = np.abs(np.linalg.det(A)) > 1e-9
    if not ok.any():
        return None
    M = np.linalg.solve(A[ok], sc[tri[ok]][..., None])[..., 0]  # (H', 3) plane hypotheses m
    norm = np.linalg.norm(M, axis=1)
    cos_tilt = M[:, 1] / np.maximum(norm, 1e-12)
    M = M[(cos_tilt >= np.cos(np.radians(conf.max_tilt_deg))) & (norm < conf.max_inv_d)]
    if not len(M):
        return None
    resid = np.abs(P @ M.T - sc[:, None]) * w[:, None]  # (K, H') reprojection residual, px
    inl = resid[:, int(np.argmax((resid < conf.tol_px).sum(0)))] < conf.tol_px
    m = None
    for _ in range(conf.refits + 1):
        if inl.sum() < conf.min_points:
            return None
        # weighted least squares in pixels: rows scaled by w so every point counts by its parallax
        m = np.linalg.lstsq(P[inl] * w[inl, None], sc[inl] * w[inl], rcond=None)[0]
        inl = np.abs(P @ m - sc) * w < conf.tol_px
    if m is None or inl.sum() < conf.min_points or m[1] <= 0 or not np.linalg.norm(m) < conf.max_inv_d:
        return None
    if m[1] / np.linalg.norm(m) < np.cos(np.radians(conf.max_tilt_deg)):
        return None
    rel = (P[inl] @ m) / sc[inl] - 1.0
    full = np.zeros(n, bool)
    full[idx[inl]] = True
    # moments in normalised units (f cancels in inv_d_for_normal)
    Pw = P[inl] * g[idx][inl, None]
    A, b = Pw.T @ Pw, Pw.T @ (sc[inl] * g[idx][inl])
    return RoadPlane(m, full, len(idx), float(1.4826 * median(np.abs(rel - median(rel)))), A, b)


@dataclass
class GroundPlane:
    """The plane n·X = d (n (3,) unit, pointing down from the camera; d > 0 the camera's height
    above it in baselines) fitted to triangulated matches; ``inliers`` (M,) bool over the fit's input."""

    n: np.ndarray
    d: float
    inliers: np.ndarray
    spread: float = 0.0  # 1.4826 × MAD of the inliers' heights (camera heights): the ground's own noise

    def height(self, X: np.ndarray) -> np.ndarray:
        """(N,) height of points X (N, 3) above the plane, in units of the camera's height."""
        return 1.0 - (X @ self.n) / self.d


def fit_ground_plane(
    X: np.ndarray, seed: int, tol: float = 0.05, max_tilt_deg: float = 20.0, min_points: int = 12, iters: int = 64
) -> GroundPlane | None:
    """RANSAC plane through candidate ground points X (M, 3) in camera-0 axes (y down): ``iters``
    three-point hypotheses with the normal within ``max_tilt_deg`` of +y, inlier band ``tol`` × d,
    least-squares refit on the inliers. None with fewer than ``min_points`` finite candidates or
    inliers. Deterministic for ``seed``. (PSC-RANSAC passes ``ground_tol``,
    ``ground_max_tilt_deg`` and ``ground_min_points``; the defaults are theirs.)"""
    finite = np.all(np.isfinite(X), 1)
    X_in, X = X, X[finite]
    if len(X) < min_points:
        return None
    rng = np.random.default_rng(seed)
    tri = rng.integers(0, len(X), (iters, 3))
    a, b, c = X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-12
    n = n / np.where(ok, norm, 1.0)[:, None]
    n *= np.where(n[:, 1] < 0, -1.0, 1.0)[:, None]  # point down (+y)
    d = np.einsum("ij,ij->i", n, a)
    ok &= (d > 0) & (n[:, 1] >= np.cos(np.radians(max_tilt_deg)))
    if not ok.any():
        return None
    resid = np.abs(X @ n[ok].T - d[ok])  # (M, hypotheses)
    score = (resid < tol * d[ok]).sum(0)
    best = int(np.argmax(score))
    inl = resid[:, best] < tol * d[ok][best]
    if inl.sum() < min_points:
        return None
    P = X[inl]
    centre = P.mean(0)
    normal = np.linalg.svd(P - centre, full_matrices=False)[2][-1]
    normal = normal if normal[1] > 0 else -normal
    dist = float(normal @ centre)
    if dist <= 0:
        return None
    full = np.zeros(len(X_in), bool)  # over the caller's rows, non-finite ones excluded
    full[np.nonzero(finite)[0][inl]] = True
    hp = 1.0 - (P @ normal) / dist
    return GroundPlane(normal, dist, full, float(1.4826 * median(np.abs(hp - median(hp)))))


#: the pairs-table columns of the moments, in this order: A's upper triangle, then b
MOMENT_COLUMNS = (
    "road_a_xx",
    "road_a_xy",
    "road_a_x1",
    "road_a_yy",
    "road_a_y1",
    "road_a_11",
    "road_b_x",
    "road_b_y",
    "road_b_1",
)
_TRIU = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def moments_to_columns(A: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """(3, 3) and (3,) moments → the nine pairs-table values of :data:`MOMENT_COLUMNS`."""
    vals = [A[i, j] for i, j in _TRIU] + list(b)
    return {k: float(v) for k, v in zip(MOMENT_COLUMNS, vals)}


def columns_to_moments(cols: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Pairs-table columns (P,) each → A (P, 3, 3), b (P, 3) (NaN where a pair has no plane)."""
    v = np.stack([np.asarray(cols[k], np.float64) for k in MOMENT_COLUMNS], 1)
    A = np.empty((len(v), 3, 3))
    for k, (i, j) in enumerate(_TRIU):
        A[:, i, j] = A[:, j, i] = v[:, k]
    return A, v[:, 6:]


def inv_d_for_normal(A: np.ndarray, b: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The plane distance's inverse (step / camera height) refitted with a fixed unit ``normal``.

    Weighted least squares of ``s = (n·x̃) · inv_d`` over the inliers: ``inv_d = nᵀb / nᵀAn``.
    ``A`` (..., 3, 3), ``b`` (..., 3), ``normal`` (..., 3) → (...)."""
    num = np.einsum("...i,...i->...", normal, b)
    den = np.einsum("...i,...ij,...j->...", normal, A, normal)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / den, np.nan)


#: the road's vertical curvature is tracked over this many pairs (a causal median): one pair's
#: curvature is noisy (its road inliers span 5-25 m), the road's changes over tens of metres.
#: Chosen on renders (``benchmarks/bench_road_bias.py``, features/README.md).
CURVATURE_WINDOW = 5
#: the largest vertical curvature the cue believes, as κ·h (camera heights / radius): a crest or sag
#: of radius 50 camera heights (≈ 80 m at 1.65 m), tighter than any road's vertical curve
MAX_CURVATURE = 0.02
#: a curvature is measured only when its regressor is not almost collinear with the plane's
#: (1 − r² above this): the road inliers must span a range of distances
MIN_CURVATURE_INDEPENDENCE = 0.02


class RoadTracker:
    """The road cue's causal state over a sequence (streaming and offline give the same numbers):

    * the road's **vertical curvature** (κ·h): the median of the last ``curvature_window``
      measured curvatures (0 before the first), with which each pair's distance is fitted;
    * the **smoothed step**: the median of the last ``step_window`` valid steps (and the number
      of road inliers behind them), carried over pairs without a plane;
    * the **carried scale**: the last pair's tracked points and the fused step
      (:class:`pairvo.features.carried_scale.ScaleFilter`).
    """

    def __init__(self, step_window: int = 5, curvature_window: int = CURVATURE_WINDOW):
        self.step_window, self.curvature_window = int(step_window), int(curvature_window)
        self.curvatures: list[float] = []
        self.photo_curvatures: list[float] = []  # the photometric sweep's own, tracked the same way
        self.steps: list[tuple[float, int]] = []
        self.scale = ScaleFilter()  # the carried scale and its fusion with the step

    def curvature(self, measured: float, photometric: bool = False) -> float:
        """Add this pair's measured curvature (NaN: none) → the tracked curvature (0 before any);
        ``photometric``: the photometric sweep's, tracked apart from the sparse fit's."""
        kept = self.photo_curvatures if photometric else self.curvatures
        if np.isfinite(measured):
            kept.append(float(np.clip(measured, -MAX_CURVATURE, MAX_CURVATURE)))
            del kept[: -self.curvature_window]
        return float(median(kept)) if kept else 0.0

    def smooth(self, step: float, n_inliers: int) -> tuple[float, int]:
        """Add this pair's step (NaN: none) → (median of the recent valid steps, their inliers in all);
        (NaN, 0) before the first."""
        if np.isfinite(step) and step > 0:
            self.steps.append((float(step), int(n_inliers)))
            del self.steps[: -self.step_window]
        if not self.steps:
            return float("nan"), 0
        return float(median([s for s, _ in self.steps])), int(sum(k for _, k in self.steps))


NORMAL_COLUMNS = ("road_nx", "road_ny", "road_nz")


def motion_normals(fitted: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """The road normal under the camera: the fitted normal (..., 3) with its component along the
    camera's motion direction (..., 3) removed, renormalised (NaN where undefined or not pointing down).

    A camera on a vehicle moves parallel to the road under it, so that road's normal is
    perpendicular to the motion. The fitted plane is the road 5-25 m ahead, whose slope can differ
    (an on-ramp, a crest), and one pair's fit is uncertain in pitch by degrees. The motion is each
    pair's own E direction, in the same reconstruction as its road points, so an error of that
    direction tilts both alike; a fixed mount pitch does not follow the body's pitch on its suspension
    (features/README.md, "Road cue bias")."""
    d = motion / np.linalg.norm(motion, axis=-1, keepdims=True)
    n = fitted - np.einsum("...i,...i->...", fitted, d)[..., None] * d
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    return np.where((n[..., 1:2] > 0) & np.isfinite(n).all(-1, keepdims=True), n, np.nan)


@dataclass
class RoadPoints:
    """The road inliers of a sequence's pairs, in the road frame of their pair's motion normal.

    A road with vertical curvature κ (a sag: κ > 0, the road rises ahead; a crest: κ < 0) is
    ``h(a) = d − κ a² / 2`` below the camera, at distance ``a`` along the road (``f``, the
    forward direction perpendicular to the normal ``n``). A point at ``x̃ = (x, y, 1)`` with
    inverse depth ``s`` lies on it where ``n·x̃ / s = d − κ (f·x̃)² / (2 s²)``, whose root is
    ``s = inv_d · r(k)``, ``r(k) = u (1 + √(1 + 2 k w / u²)) / 2`` with ``u = n·x̃``,
    ``w = (f·x̃)²`` and ``k = κ·d`` (κ·h: camera heights over the radius, independent of the
    step). So for a given ``k`` the step ``inv_d`` is linear: a weighted least squares over the
    points (weights: the squared parallax sensitivity, as :func:`fit_road_plane`).

    ``pair`` (K,) each point's pair row, ``u``, ``w``, ``s``, ``weight`` (K,); ``count`` (P,)
    points per pair; ``normal`` (P, 3) the motion normal used (NaN: none)."""

    pair: np.ndarray
    u: np.ndarray
    w: np.ndarray
    s: np.ndarray
    weight: np.ndarray
    count: np.ndarray
    normal: np.ndarray

    def _sums(self, curvature: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P,) Σ weight·s·r and Σ weight·r² for each pair's curvature (P,)."""
        k = np.asarray(curvature, np.float64)[self.pair]
        r = 0.5 * self.u * (1.0 + np.sqrt(np.maximum(1.0 + 2.0 * k * self.w / self.u**2, 0.0)))
        n = len(self.count)
        return (
            np.bincount(self.pair, weights=self.weight * self.s * r, minlength=n),
            np.bincount(self.pair, weights=self.weight * r * r, minlength=n),
        )

    def step(self, curvature: np.ndarray) -> np.ndarray:
        """(P,) the step in camera heights (``inv_d``) for each pair's curvature κ·h (P,); NaN: no points."""
        sr, rr = self._sums(curvature)
        with np.errstate(invalid="ignore", divide="ignore"):
            a = sr / rr
        return np.where((rr > 0) & (a > 0) & np.isfinite(a), a, np.nan)

    def measured_curvature(self, min_points: int, iters: int = 4) -> np.ndarray:
        """(P,) each pair's own κ·h, clipped to ±:data:`MAX_CURVATURE`: Gauss-Newton on the exact
        root from the first-order fit (``r ≈ u + k w / (2u)``: linear, ``s = a·u + c·(w / u)``,
        ``k = 2c / a``). A point beyond a crest's horizon has no root for a ``k`` (the ray misses
        the road): it sits out that iteration. NaN with fewer than ``min_points`` points, or where
        their distances do not separate a curvature from the plane (the two first-order
        regressors almost collinear: 1 − r² below :data:`MIN_CURVATURE_INDEPENDENCE`)."""
        P = len(self.count)

        def total(x: np.ndarray) -> np.ndarray:
            return np.bincount(self.pair, weights=self.weight * x, minlength=P)

        v = self.w / self.u
        uu, uv, vv, su, sv = (
            total(self.u**2),
            total(self.u * v),
            total(v * v),
            total(self.s * self.u),
            total(self.s * v),
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            independent = 1.0 - uv * uv / (uu * vv)
            a = (vv * su - uv * sv) / (uu * vv - uv * uv)
            k = np.clip(2 * (uu * sv - uv * su) / (uu * vv - uv * uv) / a, -MAX_CURVATURE, MAX_CURVATURE)
        ok = (self.count >= min_points) & (independent > MIN_CURVATURE_INDEPENDENCE) & (a > 0) & np.isfinite(k)
        a, k = np.where(ok, a, 1.0), np.where(ok, k, 0.0)
        for _ in range(iters):
            arg = 1.0 + 2.0 * k[self.pair] * self.w / self.u**2
            hit = arg > 0.25  # the ray meets the curved road well before grazing it
            q = np.sqrt(np.maximum(arg, 0.25))
            r = 0.5 * self.u * (1.0 + q)
            jr, jk = np.where(hit, r, 0.0), np.where(hit, a[self.pair] * self.w / (2.0 * self.u * q), 0.0)
            e = np.where(hit, self.s - a[self.pair] * r, 0.0)
            A11, A12, A22, g1, g2 = total(jr * jr), total(jr * jk), total(jk * jk), total(jr * e), total(jk * e)
            with np.errstate(invalid="ignore", divide="ignore"):
                det = A11 * A22 - A12 * A12
                da, dk = (A22 * g1 - A12 * g2) / det, (A11 * g2 - A12 * g1) / det
            good = np.isfinite(da) & np.isfinite(dk)
            a = np.where(good, a + da, a)
            k = np.where(good, np.clip(k + dk, -MAX_CURVATURE, MAX_CURVATURE), k)
        ok &= a > 0
        return np.where(ok, k, np.nan)


def road_points(
    m: dict[str, np.ndarray], pair_idx: np.ndarray, n_pairs: int, e_r: np.ndarray, e_t: np.ndarray, fitted: np.ndarray
) -> RoadPoints:
    """The :class:`RoadPoints` of ``n_pairs`` pairs from their matches.

    ``m``: match columns (M,) ``x0, y0, x1, y1`` (normalised) and ``road_inlier``; ``pair_idx``
    (M,) each match's pair row; ``e_r``, ``e_t`` (P, 3) the pairs' rotation vectors and unit
    directions (``T_t⁻¹ T_{t+1}``, NaN where invalid); ``fitted`` (P, 3) the pairs' fitted road
    normals (NaN: no plane)."""
    normal = motion_normals(np.asarray(fitted, np.float64), np.asarray(e_t, np.float64))
    road = np.asarray(m["road_inlier"], bool) & np.isfinite(normal[pair_idx]).all(1)
    idx, at = np.nonzero(road)[0], pair_idx[road]
    R = np.transpose(rotvec_to_matrix(np.asarray(e_r, np.float64)[at]), (0, 2, 1))  # X1 = R X0 + t
    t = -np.einsum("mij,mj->mi", R, np.asarray(e_t, np.float64)[at])
    x0 = np.stack([m["x0"][idx], m["y0"][idx]], 1).astype(np.float64)
    x1 = np.stack([m["x1"][idx], m["y1"][idx]], 1).astype(np.float64)
    s, g = inverse_depths(x0, x1, R, t)
    n = normal[at]
    forward = np.array([0.0, 0.0, 1.0]) - n[:, 2:3] * n
    forward /= np.linalg.norm(forward, axis=1, keepdims=True)
    P = np.c_[x0, np.ones(len(x0))]
    u = np.einsum("mi,mi->m", P, n)
    w = np.einsum("mi,mi->m", P, forward) ** 2
    ok = np.isfinite(s) & (s > 0) & (g > 0) & (u > 0)
    at = at[ok]
    return RoadPoints(at, u[ok], w[ok], s[ok], g[ok] ** 2, np.bincount(at, minlength=n_pairs), normal)


@dataclass
class RoadCue:
    """The road-plane cue of a sequence's pairs, all in camera heights: ``step`` (P,) each pair's
    distance to the road under the camera, the photometric sweep's where it measured one
    (``photometric`` (P,) bool), else the sparse plane's; ``sigma`` (P,) its log uncertainty; the
    motion ``normal`` (P, 3) and the tracked vertical ``curvature`` (P,, κ·h) it was fitted with
    (NaN: no road); ``sparse_step`` and ``photo_step`` (P,) the two cues apart; ``smoothed`` (P,)
    the running median of the recent valid steps, ``support`` (P,) the sparse road inliers behind
    it (NaN and 0 before the first road step); ``carried`` the scale carried through tracked points
    and fused with ``step`` (:class:`pairvo.features.carried_scale.CarriedScale`)."""

    step: np.ndarray
    normal: np.ndarray
    curvature: np.ndarray
    smoothed: np.ndarray
    support: np.ndarray
    carried: CarriedScale
    sigma: np.ndarray
    photometric: np.ndarray
    sparse_step: np.ndarray
    photo_step: np.ndarray


def road_cue(
    cols: dict[str, np.ndarray],
    m: dict[str, np.ndarray],
    pair_idx: np.ndarray,
    tracker: RoadTracker | None = None,
    min_points: int = RoadPlaneConfig.min_points,
) -> RoadCue:
    """Pairs (P,) in order and their matches (``m``, ``pair_idx`` as :func:`road_points`)
    → their :class:`RoadCue`. Pass a ``tracker`` to carry the state across calls (streaming, one
    pair per call); offline, one tracker spans the sequence. ``cols`` needs the fitted normal
    (``road_n*``), the pose (``e_r*``, ``e_t*``, ``status``) and ``road_n_inliers``."""
    tracker = tracker if tracker is not None else RoadTracker()
    P = len(cols["status"])
    ok = np.asarray(cols["status"]) == "ok"
    e_r = np.stack([np.asarray(cols[k], np.float64) for k in ("e_rx", "e_ry", "e_rz")], 1)
    e_t = np.stack([np.asarray(cols[k], np.float64) for k in ("e_tx", "e_ty", "e_tz")], 1)
    valid = ok & np.isfinite(e_r).all(1) & np.isfinite(e_t).all(1)
    e_r, e_t = np.where(valid[:, None], e_r, 0.0), np.where(valid[:, None], e_t, np.nan)
    fitted = np.stack([np.asarray(cols[k], np.float64) for k in NORMAL_COLUMNS], 1)
    points = road_points(m, np.asarray(pair_idx, np.int64), P, e_r, e_t, fitted)
    measured = points.measured_curvature(min_points)
    n_inl = np.nan_to_num(np.asarray(cols["road_n_inliers"], np.float64), nan=0.0)
    curvature = np.array([tracker.curvature(k) for k in measured])
    sparse = np.where(points.count >= min_points, points.step(curvature), np.nan)
    photo, photo_sigma, photo_curvature = _photometric_cue(cols, valid, tracker)
    use = np.isfinite(photo)
    step = np.where(use, photo, sparse)
    sigma = np.where(use, photo_sigma, np.where(np.isfinite(sparse), ROAD_SIGMA, np.nan))
    curvature = np.where(use, photo_curvature, curvature)
    smoothed, support = np.full(P, np.nan), np.zeros(P, np.int64)
    for p in range(P):
        smoothed[p], support[p] = tracker.smooth(step[p], int(n_inl[p]))
    carried = carried_scale(m, np.asarray(pair_idx, np.int64), e_r, e_t, valid, step, tracker.scale, sigma)
    return RoadCue(step, points.normal, curvature, smoothed, support, carried, sigma, use, sparse, photo)


def _photometric_cue(
    cols: dict[str, np.ndarray], valid: np.ndarray, tracker: RoadTracker
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pairs' photometric step, its log sigma and the tracked curvature it was corrected with
    (P,) each, from the ``road_photo_*`` columns (NaN step where a pair has none)."""
    P = len(valid)
    if not all(c in cols for c in PHOTO_COLUMNS):
        return np.full(P, np.nan), np.full(P, np.nan), np.zeros(P)
    get = lambda what: np.stack(  # noqa: E731
        [np.asarray(cols[f"road_photo_{what}{b}"], np.float64) for b in range(N_BINS)], 1
    )
    step, dist, sig = get("step"), get("dist"), get("sigma")
    step = np.where(valid[:, None], step, np.nan)
    measured = photometric_curvature(step, dist, MAX_CURVATURE)
    curvature = np.array([tracker.curvature(k, photometric=True) for k in measured])
    photo, photo_sigma = photometric_step(step, dist, sig, curvature)
    return photo, photo_sigma, curvature
