"""The road's distance from every road pixel: a plane sweep of the road patch between two frames.

The sparse road cue (:mod:`pairvo.features.road_plane`) fits the plane to the PSC inliers in the road
region. On a real street those are rarely on the asphalt, which has little texture at keypoint
scale: they sit on kerb stones, raised pavements, gutters and verges, 5–15 cm above the road, and
which of them win depends on the image size (on the real KITTI 06 clip the sparse cue reads the
step +6 % long at the recorded size, +1 % at half size). The asphalt still has texture at pixel
scale, and with the pair's pose ``X1 = R·X0 + t`` (``t`` unit) and the road's normal ``n`` the
road induces the homography ``H(k) = K (R + k·t·nᵀ) K⁻¹`` between the frames, with one unknown,
``k = 1 / d`` (the step in camera heights). This module sweeps ``k``: it warps frame 1 onto
frame 0's road patch for each candidate and scores the zero-normalised cross-correlation (ZNCC:
blind to a change of exposure), separately in :data:`N_BINS` bins of ground distance, so that the
read-time cue can correct each bin for the road's vertical curvature (a sag or crest ahead,
:class:`pairvo.features.road_plane.RoadPoints`) and weigh it by its own uncertainty.

The patch is the road ahead of the camera, in camera heights on the road plane: lateral offset
within ``photo_lateral`` (the lane the camera drives in and the edges of the lanes beside it) and
ground distance from ``photo_near`` to ``photo_far``. Pixel sampling and blur are set in
normalised image units, so the cue reads the same at any image size.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from pairvo.core.stats import median

#: ground-distance bins of the sweep (log-spaced from the road cue's ``photo_near`` to ``photo_far``)
N_BINS = 3
#: the pairs-table columns, per bin b: the planar step (camera heights), the bin's median ground
#: distance (camera heights) and the step's log uncertainty
PHOTO_COLUMNS = tuple(f"road_photo_{what}{b}" for b in range(N_BINS) for what in ("step", "dist", "sigma"))
#: a pair's photometric log sigma: its bins' least-squares sigma combined, × PHOTO_SIGMA_SCALE (that
#: sigma counts the blurred, densely sampled pixels as independent and ignores the pose's error: on
#: the rendered open_road, park and night test sequences of the corpus the median |log error| is
#: 12 / 11 / 23 × its median, so 1.48 × 12 ≈ 18 for a Gaussian), at least PHOTO_SIGMA (the
#: per-pair error on day renders is 1.5-3 %)
PHOTO_SIGMA_SCALE = 18.0
PHOTO_SIGMA = 0.02
#: the least log sigma of a pair whose sweep measured one bin only (nothing to check it against)
SINGLE_BIN_SIGMA = 0.05
#: candidates of the coarse sweep (no sparse plane to centre on): log-spaced over the plausible steps
#: (0.13 apart in log step, well inside the fine sweep's ± photo_span around the best of them)
COARSE_SAMPLES = 41
#: the coarse sweep reads every COARSE_STRIDE-th sample in each direction of the grid: it runs on
#: an image blurred 2× more, whose texture that sparser grid still samples (a quarter of the cost)
COARSE_STRIDE = 2
COARSE_MIN_STEP = 0.01  # camera heights per pair (1.6 cm at KITTI's 1.65 m)
#: rows above the patch kept for frame 1's samples, × f (≈ 2.9°: more pitch than a pair turns)
CROP_MARGIN = 0.05


@dataclass
class PhotometricRoad:
    """Per ground-distance bin (:data:`N_BINS`,): ``step`` the step in camera heights that best
    aligns the bin's road pixels (a plane with the given normal), ``dist`` the bin's median
    ground distance in camera heights, ``sigma`` the step's log uncertainty; NaN where a bin has
    too few pixels or no clear minimum inside the sweep."""

    step: np.ndarray
    dist: np.ndarray
    sigma: np.ndarray

    def columns(self) -> dict[str, float | None]:
        """The pairs-table values of :data:`PHOTO_COLUMNS` (None, a null, where a bin measured nothing)."""
        out: dict[str, float | None] = {}
        for b in range(N_BINS):
            ok = bool(np.isfinite(self.step[b]))
            out[f"road_photo_step{b}"] = float(self.step[b]) if ok else None
            out[f"road_photo_dist{b}"] = float(self.dist[b]) if ok else None
            out[f"road_photo_sigma{b}"] = float(self.sigma[b]) if ok else None
        return out


@functools.lru_cache(maxsize=4)
def _sample_grid(shape: tuple[int, int], K: tuple[float, ...], grid: int) -> tuple[np.ndarray, np.ndarray]:
    """The sampled pixels (N, 2) int of an image of ``shape`` (H, W) every ``grid`` px, 2 px in from
    its border, and their normalised coordinates x̃ (N, 3) under ``K`` (9 values, row-major):
    the same for every pair of a sequence, so kept."""
    H, W = shape
    vs, us = np.mgrid[2 : H - 2 : grid, 2 : W - 2 : grid]
    pix = np.c_[us.ravel(), vs.ravel()]
    P = np.c_[pix, np.ones(len(pix))] @ np.linalg.inv(np.reshape(K, (3, 3))).T
    pix.setflags(write=False)
    P.setflags(write=False)
    return pix, P


def _band_pass(image: np.ndarray, sigma: float, wide: float) -> np.ndarray:
    """(H, W) float32: ``image`` blurred by ``sigma`` px less its local mean over a box as wide as
    a Gaussian of σ = ``wide`` px (√12 σ; a box costs the same at any width, a wide Gaussian
    several times the fine blur), plus 512, so every value stays apart from the −1 of samples
    outside the image. What the sweep matches is the road's texture; the smooth light over it — a
    car's own headlight beams, which move with the camera, vignetting, the gradients of large
    shadows — is taken out."""
    fine = cv2.GaussianBlur(image.astype(np.float32), (0, 0), sigma)
    box = 2 * int(round(np.sqrt(12.0) * wide / 2.0)) + 1
    out = np.asarray(cv2.blur(fine, (box, box), borderType=cv2.BORDER_REFLECT_101), np.float32)
    np.subtract(fine, out, out=out)
    out += np.float32(512.0)
    return out


#: points per row of the maps handed to cv2.remap, which needs maps under 32767 in each dimension
REMAP_ROW = 1024


def _remap_points(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples (n,) of ``image`` (H, W) float32 at the pixel positions ``x``, ``y`` (n,)
    float32; −1 outside the image. The positions are laid out in rows of :data:`REMAP_ROW`, the
    last row padded with a position far outside any image."""
    n = len(x)
    rows = -(-n // REMAP_ROW)
    maps = np.full((2, rows * REMAP_ROW), -1e4, np.float32)
    maps[0, :n] = x
    maps[1, :n] = y
    out = cv2.remap(
        image,
        maps[0].reshape(rows, REMAP_ROW),
        maps[1].reshape(rows, REMAP_ROW),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=-1.0,
    )
    return out.reshape(-1)[:n]


def _bin_costs(v0: np.ndarray, v1: np.ndarray, cell: np.ndarray, n_bins: int, min_pixels: int) -> np.ndarray:
    """ZNCC cost ``1 − ρ`` (S, B) of frame 0's values ``v0`` (N,) float64 against each candidate's
    ``v1`` (S, N) float32 (summed in float64), per bin ``cell`` (N,); NaN where a bin has fewer
    than ``min_pixels`` pixels seen in every candidate."""
    seen = (v1 >= 0).all(0)
    cost = np.full((len(v1), n_bins), np.nan)
    for b in range(n_bins):
        s = seen & (cell == b)
        if np.count_nonzero(s) < min_pixels:
            continue
        x = v0[s]
        x = x - x.mean()
        y = v1[:, s].astype(np.float64)
        y -= y.mean(1, keepdims=True)
        den = np.sqrt((x @ x) * np.einsum("ij,ij->i", y, y))
        cost[:, b] = 1.0 - (y @ x) / np.maximum(den, 1e-12)
    return cost


def _minimum(log_k: np.ndarray, cost: np.ndarray, n_pixels: int) -> tuple[float, float]:
    """The parabolic minimum of ``cost`` (S,) finite over evenly spaced ``log_k`` (S,) → (step, log
    sigma); NaN at an edge of the sweep or without curvature. The sigma is least squares' (the
    ZNCC cost is the SSD of the normalised patch over 2N, so var(log k) = 2·cost / (N·cost''))."""
    i = int(np.argmin(cost))
    if i <= 0 or i >= len(cost) - 1:
        return float("nan"), float("nan")
    c0, c1, c2 = cost[i - 1 : i + 2].tolist()  # Python floats: the same double arithmetic, no numpy scalars
    h = float(log_k[1] - log_k[0])
    curv = (c0 - 2.0 * c1 + c2) / h**2
    if not curv > 0:
        return float("nan"), float("nan")
    shift = 0.5 * (c0 - c2) / (c0 - 2.0 * c1 + c2)
    best = c1 - 0.25 * (c0 - c2) * shift
    sigma = math.sqrt(2.0 * max(best, 1e-6) / (n_pixels * curv))
    return float(np.exp(log_k[i] + shift * h)), sigma


def _road_samples(
    shape: tuple[int, int], K: np.ndarray, grid: int, n: np.ndarray, conf, body_rows: np.ndarray | None, edge_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """The sweep's frame-0 samples, every ``grid`` px, of an image of ``shape`` (H, W) under ``K``
    (3, 3) on the road of normal ``n`` (3,): x̃ (N, 3), u = n·x̃ (N,), ground distance (N,, camera
    heights), pixel (N, 2) and distance bin (N,), off ``body_rows`` (W,; None: no body) by
    ``edge_px``. None: too few."""
    pix, P = _sample_grid(shape, tuple(K.ravel()), grid)
    u = P @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        dist = np.where(u > 0, 1.0 / u, np.inf)  # ground distance in camera heights (depth / height)
        lateral = np.where(u > 0, P[:, 0] / u, np.inf)
    edges = conf.photo_near * (conf.photo_far / conf.photo_near) ** (np.arange(N_BINS + 1) / N_BINS)
    sel = (u > 0) & (dist >= edges[0]) & (dist < edges[-1]) & (np.abs(lateral) < conf.photo_lateral)
    if body_rows is not None:
        # the blur spreads the body's edge: frame-0 samples that near it sit out as well
        sel &= pix[:, 1] < np.asarray(body_rows, np.float64)[pix[:, 0]] - edge_px
    if sel.sum() < conf.photo_min_pixels:
        return None
    P, u, dist, pix = P[sel], u[sel], dist[sel], pix[sel]
    cell = np.clip(np.searchsorted(edges, dist, side="right") - 1, 0, N_BINS - 1)
    return P, u, dist, pix, cell


def photometric_road(
    img0: np.ndarray,
    img1: np.ndarray,
    K: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    normal: np.ndarray,
    centre: float | None,
    conf,
    body_rows: np.ndarray | None = None,
) -> PhotometricRoad | None:
    """Sweep the road plane's distance between gray frames ``img0``, ``img1`` (H, W) uint8.

    ``K`` (3, 3) both frames' camera; ``R`` (3, 3), ``t`` (3,) the pair's pose, ``X1 = R·X0 + t``
    with ``t`` unit; ``normal`` (3,) the road's unit normal in camera-0 axes, pointing down;
    ``centre``: the step (camera heights) to search around (the sparse cue's), None or NaN for a
    coarse sweep over every plausible step first; ``conf``: the preset's
    :class:`pairvo.features.road_plane.RoadPlaneConfig` (its ``photo_*`` fields). None when the patch
    holds no bin with enough pixels. ``body_rows`` (W,) int: per pixel column the first row of the
    camera's own vehicle (:class:`pairvo.features.body_mask.BodyMask`; None: none in view): samples on
    it in frame 0, or whose frame-1 position falls on it, sit out.
    """
    K = np.asarray(K, np.float64)
    f = float(K[0, 0])
    sigma_px = conf.photo_blur * f
    edge_px = 3.0 * sigma_px  # how far the blur spreads an edge (the body's, the crop's)
    grid = max(1, int(round(conf.photo_grid * f)))
    samples = _road_samples(img0.shape[:2], K, grid, np.asarray(normal, np.float64), conf, body_rows, edge_px)
    if samples is None:
        return None
    P, u, dist, pix, cell = samples
    # only the rows from a little above the patch down are blurred and sampled: the road moves
    # down in frame 1 as the camera advances, and up by under CROP_MARGIN × f where it pitches
    top = max(0, int(pix[:, 1].min() - CROP_MARGIN * f - edge_px))
    a0, a1 = (_band_pass(img[top:], sigma_px, conf.photo_highpass * sigma_px) for img in (img0, img1))
    v0 = a0[pix[:, 1] - top, pix[:, 0]].astype(np.float64)
    # frame 1's pixel of x̃0 on the plane k: K (R·x̃0 + k·t·(n·x̃0)) = a + k·b, then divided by z
    Kc = K - np.array([[0.0, 0, 0], [0, 0, top], [0, 0, 0]])  # the crop's camera: rows from ``top``
    a = (P @ (Kc @ np.asarray(R, np.float64)).T).astype(np.float32)
    b = (u[:, None] * (Kc @ np.asarray(t, np.float64))[None, :]).astype(np.float32)
    # each coordinate's own contiguous row: the products below then run at full speed
    ax, ay, az = np.ascontiguousarray(a.T)
    bx, by, bz = np.ascontiguousarray(b.T)
    body_limit = None if body_rows is None else np.asarray(body_rows, np.float32) - np.float32(top + edge_px)

    def costs(log_k: np.ndarray, image: np.ndarray, keep=slice(None), min_pixels=conf.photo_min_pixels) -> np.ndarray:
        """ZNCC cost (S, B) of the samples ``keep`` for the candidates ``log_k`` (S,) on ``image``."""
        k = np.exp(log_k).astype(np.float32)[:, None]
        # frame 1's pixel: (a + k·b) divided by its z where the point is in front of the camera;
        # elsewhere a position far outside the image (samples −1)
        den = k * bz[keep]
        den += az[keep]
        front = den > 1e-6
        x = k * bx[keep]
        x += ax[keep]
        y = k * by[keep]
        y += ay[keep]
        with np.errstate(divide="ignore", invalid="ignore"):
            x /= den
            y /= den
        if body_limit is not None:  # a frame-1 position on the body: as if outside the image
            columns = np.clip(np.where(front, x, 0.0), 0, len(body_limit) - 1).astype(np.int64)
            front &= y < body_limit[columns]
        x[~front] = -1e4
        y[~front] = -1e4
        v1 = _remap_points(image, x.ravel(), y.ravel()).reshape(len(log_k), -1)
        return _bin_costs(v0[keep], v1, cell[keep], N_BINS, min_pixels)

    if centre is None or not (np.isfinite(centre) and centre > 0):
        # no sparse plane: the best summed cost over every plausible step, on a blurrier image
        # and a sparser grid (COARSE_STRIDE), so the bins keep their share of the minimum count
        coarse = np.linspace(np.log(COARSE_MIN_STEP), np.log(conf.max_inv_d), COARSE_SAMPLES)
        blurry = cv2.GaussianBlur(a1, (0, 0), 2.0 * sigma_px)
        sparse = ((pix[:, 0] // grid) % COARSE_STRIDE == 0) & ((pix[:, 1] // grid) % COARSE_STRIDE == 0)
        few = max(10, conf.photo_min_pixels // COARSE_STRIDE**2)
        total = np.nansum(costs(coarse, blurry, sparse, few), 1)
        centre = float(np.exp(coarse[int(np.argmin(total))]))
    log_k = np.log(centre) + np.linspace(-conf.photo_span, conf.photo_span, conf.photo_samples)
    cost = costs(log_k, a1)
    step, med, sig = np.full(N_BINS, np.nan), np.full(N_BINS, np.nan), np.full(N_BINS, np.nan)
    for b in range(N_BINS):
        if not np.isfinite(cost[:, b]).all():
            continue
        in_bin = dist[cell == b]
        step[b], sig[b] = _minimum(log_k, cost[:, b], len(in_bin))
        med[b] = float(median(in_bin))
    if not np.isfinite(step).any():
        return None
    return PhotometricRoad(step, med, sig)


def photometric_curvature(step: np.ndarray, dist: np.ndarray, max_curvature: float) -> np.ndarray:
    """(P,) each pair's own vertical curvature κ·h from its bins (P, B): to first order a bin at
    ground distance ``a`` reads ``log step_b = log inv_d + k·a²/2``, a line in ``a²/2`` whose slope is
    ``k``; clipped to ± ``max_curvature``. NaN with fewer than two bins."""
    step, dist = np.asarray(step, np.float64), np.asarray(dist, np.float64)
    ok = np.isfinite(step) & (step > 0) & np.isfinite(dist)
    x = np.where(ok, 0.5 * dist**2, 0.0)
    y = np.log(np.where(ok, step, 1.0))
    n = ok.sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mx, my = (x * ok).sum(1) / n, (y * ok).sum(1) / n
        sxx = (ok * (x - mx[:, None]) ** 2).sum(1)
        k = (ok * (x - mx[:, None]) * (y - my[:, None])).sum(1) / sxx
    return np.where((n >= 2) & (sxx > 0), np.clip(k, -max_curvature, max_curvature), np.nan)


def photometric_step(
    step: np.ndarray,
    dist: np.ndarray,
    sigma: np.ndarray,
    curvature: np.ndarray,
    floor: float = PHOTO_SIGMA,
    scale: float = PHOTO_SIGMA_SCALE,
):
    """The pairs' photometric step from their bins, corrected for the road's vertical curvature.

    ``step``, ``dist``, ``sigma`` (P, B) the pairs-table bins (:data:`PHOTO_COLUMNS`);
    ``curvature`` (P,) the tracked κ·h (:class:`pairvo.features.road_plane.RoadTracker`). A bin at ground
    distance ``a`` sees the road ``κa²/2`` above the plane under the camera, so its planar step
    reads ``1 / (1 − k·a²/2)`` too long (``k = κ·h``, ``a`` in camera heights); bins where that
    factor passes 1 ± 0.3 sit out. The bins combine in log step by inverse variance. The pair's log
    sigma is the largest of their combined sigma × ``scale`` (:data:`PHOTO_SIGMA_SCALE`), ``floor``
    and the bins' own disagreement (their weighted spread about the mean; a bin locked on a parked
    car or a shadow's edge disagrees with the others), and at least :data:`SINGLE_BIN_SIGMA` for a
    pair with one bin, which nothing checks. Returns (step (P,), log sigma (P,)); NaN where no bin
    holds."""
    step, dist, sigma = (np.asarray(x, np.float64) for x in (step, dist, sigma))
    drop = 0.5 * np.asarray(curvature, np.float64)[:, None] * dist**2
    ok = np.isfinite(step) & (step > 0) & np.isfinite(dist) & np.isfinite(sigma) & (np.abs(drop) < 0.3)
    with np.errstate(invalid="ignore", divide="ignore"):
        log_step = np.log(np.where(ok, step, 1.0)) + np.log1p(-np.where(ok, drop, 0.0))
        w = np.where(ok, 1.0 / np.maximum(sigma, 1e-4) ** 2, 0.0)
        total = w.sum(1)
        mean = (w * log_step).sum(1) / total
        spread = np.sqrt((w * (log_step - mean[:, None]) ** 2).sum(1) / total)
    has = total > 0
    n = ok.sum(1)
    spread = np.where(n > 1, spread * np.sqrt(n / np.maximum(n - 1, 1)), SINGLE_BIN_SIGMA)
    sig = np.maximum(np.maximum(scale / np.sqrt(np.where(has, total, 1.0)), floor), spread)
    return np.where(has, np.exp(mean), np.nan), np.where(has, sig, np.nan)
