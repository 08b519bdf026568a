"""Density-peak clustering (Rodriguez & Laio, Science 2014), the clustering behind PSC-RANSAC.

Generic: N points in D dimensions in, one label per point out (−1 for isolated points), with
each point's density ρ, its distance δ to the nearest denser point, and the cluster halos.
PSC-RANSAC (:mod:`pairvo.features.psc_ransac`) clusters match displacements with it; the parameters
and the reasons for their values are in ``features/README.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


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


def density_peaks(
    X: np.ndarray,
    dc_quantile: float = 0.02,
    center_delta: float = 2.0,
    center_rho_quantile: float = 0.5,
    isolated_rho: float = 0.5,
) -> DensityPeaks:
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
    m = int(dc_quantile * (n * n - n - 1)) // 2  # index into the sorted unique pair distances
    k = min(n - 1, max(16, int(1.5 * dc_quantile * n) + 2))
    _, nn = tree.query(X, k=k + 1)  # includes the point itself (never "denser" than itself)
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
    order = np.lexsort((np.arange(n), -rho))  # decreasing density, ties by index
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
        j = int(np.argmin(d))  # first minimum = lowest rank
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
    for i in order:  # decreasing density: parents are labelled first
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


def density_peaks_capped(
    X: np.ndarray,
    max_points: int,
    dc_quantile: float = 0.02,
    center_delta: float = 2.0,
    center_rho_quantile: float = 0.5,
    isolated_rho: float = 0.5,
) -> DensityPeaks:
    """:func:`density_peaks` of the first ``max_points`` rows of X (N, D) (the caller orders them
    best first); every later row joins its nearest clustered row: its label, ρ and halo flag, and
    its distance to that row as δ. Bounds the quadratic part of the cost at large N."""
    n = len(X)
    if n <= max_points:
        return density_peaks(X, dc_quantile, center_delta, center_rho_quantile, isolated_rho)
    head = density_peaks(X[:max_points], dc_quantile, center_delta, center_rho_quantile, isolated_rho)
    tail = X[max_points:]
    dist, nearest = cKDTree(X[:max_points]).query(tail, k=1)
    return DensityPeaks(
        np.concatenate([head.labels, head.labels[nearest]]),
        np.concatenate([head.rho, head.rho[nearest]]),
        np.concatenate([head.delta, dist]),
        np.concatenate([head.halo, head.halo[nearest]]),
        head.dc,
    )
