"""Density-peak clustering (Rodriguez & Laio, Science 2014), the clustering behind PSC-RANSAC.

Generic: N points in D dimensions in, one label per point out (−1 for isolated points), with
each point's density ρ, its distance δ to the nearest denser point, and the cluster halos.
PSC-RANSAC (:mod:`pairvo.features.psc_ransac`) clusters match displacements with it; the parameters
and the reasons for their values are in ``features/README.md``.
"""

from __future__ import annotations

import math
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
    """Euclidean distances (P,) of the row pairs X[a], X[b] (one formula everywhere: exact ties).

    Column by column, the squares added in column order: the same sum, bit for bit, as numpy's
    row sum of fewer than 8 terms, at a quarter of its cost."""
    if X.shape[1] >= 8:  # numpy sums 8 or more terms pairwise
        return np.sqrt(np.square(X[a] - X[b]).sum(1))
    total = np.zeros(len(a))
    for c in range(X.shape[1]):
        column = X[:, c]
        d = column[a] - column[b]
        d *= d
        total += d
    return np.sqrt(total)


#: below this many pairs every pair is measured: the radius search costs more than it saves
ALL_PAIRS_BELOW = 20_000
#: the radius search's growth per round (its pairs grow about RADIUS_GROWTH ** D times)
RADIUS_GROWTH = 1.5
#: the neighbours searched first for a point with no denser point within the radius
NEAREST_SCAN = 16


def _close_pairs(X: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray, float, cKDTree | None]:
    """Pairs (P, 2) of rows of X (N, D) closer than a radius r, their distances (P,), r (inf:
    every pair) and the k-d tree searched (None: every pair). More than ``m`` pairs, so the
    (m+1)-th smallest distance of all pairs is among them: r starts where the central 80 % of the
    points, spread evenly, would hold that many and grows until the pairs suffice (at X's
    diameter every pair is in)."""
    n, dim = X.shape
    if n * (n - 1) // 2 < ALL_PAIRS_BELOW:
        pairs = np.stack(np.triu_indices(n, 1), 1)
        return pairs, _pair_dist(X, pairs[:, 0], pairs[:, 1]), np.inf, None
    tree = cKDTree(X)
    # low for clustered points (the loop grows it, and short radii are cheap), never an outlier's
    lo, hi = np.percentile(X, [10.0, 90.0], axis=0)
    box = np.prod(np.maximum((hi - lo) / 0.8, 1e-12))
    ball = np.pi ** (dim / 2) / math.gamma(dim / 2 + 1)  # the unit ball's volume
    r = max(float(2.0 * (m + 1) * box / (ball * n * n)) ** (1.0 / dim), 1e-12)
    while True:
        pairs = tree.query_pairs(r, output_type="ndarray")
        d = _pair_dist(X, pairs[:, 0], pairs[:, 1])
        # the cut-off well inside r: a pair the tree left out at r (its own rounding) is longer
        if len(d) > m and float(np.partition(d, m)[m]) < r * (1 - 1e-9):
            return pairs, d, r, tree
        r *= RADIUS_GROWTH


def _nearest_denser(
    X: np.ndarray,
    pairs: np.ndarray,
    pair_d: np.ndarray,
    radius: float,
    tree: cKDTree | None,
    order: np.ndarray,
    rank: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """δ (N,) and the nearest denser point (N,) of every point of X (N, D) but the densest
    (``order[0]``, left to the caller), ties in distance by rank: from the ``pairs`` (P, 2)
    within ``radius`` of :func:`_close_pairs` and their distances ``pair_d`` (P,), then for the points
    with no denser point well inside the radius, their k nearest neighbours in ``tree`` and last a
    scan over the denser points. ``order``: the points by decreasing density, ``rank`` its inverse."""
    n = len(X)
    # δ from the pairs within r: each point's closest denser partner, ties in distance by rank
    a, b = pairs[:, 0], pairs[:, 1]
    a_denser = rank[a] < rank[b]
    lower, upper = np.where(a_denser, b, a), np.where(a_denser, a, b)  # the less dense, the denser
    by_point = np.argsort(lower, kind="stable")
    lower, d_sorted, upper_rank = lower[by_point], pair_d[by_point], rank[upper[by_point]]
    starts = np.searchsorted(lower, np.arange(n))
    has = np.zeros(n, bool)
    has[lower] = True
    best_d = np.full(n, np.inf)
    nneigh = np.zeros(n, np.int64)
    if len(lower):
        group = starts[has]
        best_d[has] = np.minimum.reduceat(d_sorted, group)
        tied_rank = np.where(d_sorted == best_d[lower], upper_rank, n)
        nneigh[has] = order[np.minimum.reduceat(tied_rank, group)]
    delta = best_d.copy()
    # points with no denser point within r, or whose closest one is at r (one outside could tie
    # it): exact scan over all denser points
    unsure = ~(best_d < radius * (1 - 1e-9))
    unsure[order[0]] = False
    scan = np.nonzero(unsure)[0]
    if len(scan) and tree is not None:
        # first their k nearest neighbours; a denser one well inside the k-th distance is the answer
        k = min(n, NEAREST_SCAN)
        nn = tree.query(X[scan], k=k)[1]
        dnn = _pair_dist(X, np.repeat(scan, k), nn.ravel()).reshape(len(scan), k)
        key = np.where(rank[nn] < rank[scan][:, None], dnn, np.inf)
        near = key.min(1)
        cand_rank = np.where(key == near[:, None], rank[nn], n).min(1)
        found = near < dnn.max(1) * (1 - 1e-9)
        delta[scan[found]], nneigh[scan[found]] = near[found], order[cand_rank[found]]
        scan = scan[~found]
    if len(scan):
        # the rest (mostly the clusters' densest points: few are denser) against the denser points
        # in rank order, the less dense masked off; argmin takes the first minimum = the lowest rank
        r = int(rank[scan].max())
        d = _pair_dist(X, np.repeat(scan, r), np.tile(order[:r], len(scan))).reshape(len(scan), r)
        d[np.arange(r)[None, :] >= rank[scan][:, None]] = np.inf
        j = np.argmin(d, 1)
        delta[scan], nneigh[scan] = d[np.arange(len(scan)), j], order[j]
    return delta, nneigh


def density_peaks(
    X: np.ndarray,
    dc_quantile: float = 0.02,
    center_delta: float = 2.0,
    center_rho_quantile: float = 0.5,
    isolated_rho: float = 0.5,
) -> DensityPeaks:
    """Rodriguez & Laio (2014) clustering of X (N, D), in about O(N log N + q·N²) with a k-d tree.

    d_c = the ``dc_quantile`` quantile of the N(N−1)/2 pairwise distances (exact order statistic);
    ρ_i = #{j ≠ i : d_ij ≤ d_c} (R&L's cut-off kernel: with q = 2 % a point has 0.02·N
    neighbours on average); δ_i = distance to the nearest point of higher density, ties in ρ
    broken by index (max distance for the densest). Centres: δ ≥ center_delta·d_c and
    ρ ≥ quantile(ρ, center_rho_quantile); points with high δ and ρ < isolated_rho (no neighbour
    within d_c) are isolated (label −1). Every other point takes the label of its nearest
    denser point. Halo: ρ below its cluster's border density (the highest mean ρ of two points
    of different clusters closer than d_c). Deterministic.

    Only the pairs closer than a radius r ≥ d_c are enumerated (:func:`_close_pairs`); δ comes
    from them, with an exact scan over the denser points for the few points (local maxima) with
    no denser point within r. Same result as the O(N²) definition (tested)."""
    X = np.ascontiguousarray(X, np.float64)
    n = len(X)
    if n == 0:
        z = np.zeros(0)
        return DensityPeaks(np.zeros(0, np.int32), z, z, np.zeros(0, bool), 0.0)
    if n == 1:
        return DensityPeaks(np.zeros(1, np.int32), np.zeros(1), np.zeros(1), np.zeros(1, bool), 1.0)
    m = int(dc_quantile * (n * n - n - 1)) // 2  # index into the sorted pair distances
    pairs, pd_, radius, tree = _close_pairs(X, m)
    pa_, pb_ = pairs[:, 0], pairs[:, 1]
    dc = max(float(np.partition(pd_, m)[m]), 1e-9)
    close = pd_ <= dc
    rho = (np.bincount(pa_[close], minlength=n) + np.bincount(pb_[close], minlength=n)).astype(np.float64)
    order = np.lexsort((np.arange(n), -rho))  # decreasing density, ties by index
    rank = np.empty(n, np.int64)
    rank[order] = np.arange(n)
    delta, nneigh = _nearest_denser(X, pairs, pd_, radius, tree, order, rank)
    top = order[0]
    delta[top] = float(_pair_dist(X, np.full(n, top), np.arange(n)).max())
    nneigh[top] = top
    high_delta = delta >= center_delta * dc
    dense = rho >= np.quantile(rho, center_rho_quantile)
    center = high_delta & dense
    center[top] = True
    isolated = high_delta & (rho < isolated_rho) & ~center
    # every other point takes its nearest denser point's label: follow nneigh (always denser, so
    # every chain ends) to a centre or an isolated point by pointer doubling; centres are
    # numbered in decreasing density
    root = np.where(center | isolated, np.arange(n), nneigh)
    while True:
        up = root[root]
        if np.array_equal(up, root):
            break
        root = up
    ranked_centres = order[center[order]]
    centre_label = np.full(n, -1, np.int32)
    centre_label[ranked_centres] = np.arange(len(ranked_centres), dtype=np.int32)
    labels = centre_label[root]
    next_label = len(ranked_centres)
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
