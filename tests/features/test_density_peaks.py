"""The k-d-tree density-peak clustering against the O(N²) definition it implements."""

from __future__ import annotations

import numpy as np
import pytest

from pairvo.features.clustering import density_peaks


def reference_density_peaks(X, dc_quantile, center_delta, center_rho_quantile, isolated_rho):
    """Straight O(N²) Rodriguez & Laio with the cut-off kernel: full distance matrix, exact
    quantile of the off-diagonal distances, ρ = neighbours within d_c, δ by scanning the denser."""
    n = len(X)
    D = np.sqrt(np.square(X[:, None, :] - X[None, :, :]).sum(-1))
    iu = np.triu_indices(n, 1)
    dc = max(float(np.sort(D[iu])[int(dc_quantile * (n * n - n - 1)) // 2]), 1e-9)
    rho = ((D <= dc).sum(1) - 1).astype(float)
    order = np.lexsort((np.arange(n), -rho))
    delta, nneigh = np.empty(n), np.empty(n, int)
    for r, i in enumerate(order):
        if r == 0:
            delta[i], nneigh[i] = D[i].max(), i
        else:
            j = int(np.argmin(D[i, order[:r]]))
            delta[i], nneigh[i] = D[i, order[j]], order[j]
    high = delta >= center_delta * dc
    center = high & (rho >= np.quantile(rho, center_rho_quantile))
    center[order[0]] = True
    isolated = high & (rho < isolated_rho) & ~center
    labels, nxt = np.full(n, -1), 0
    for i in order:
        if center[i]:
            labels[i], nxt = nxt, nxt + 1
        elif not isolated[i]:
            labels[i] = labels[nneigh[i]]
    halo = np.zeros(n, bool)
    for c in range(nxt):
        border = 0.0
        for a in range(n):
            for b in np.nonzero((D[a] < dc) & (labels != labels[a]) & (labels >= 0))[0]:
                if labels[a] == c or labels[b] == c:
                    if labels[a] >= 0:
                        border = max(border, 0.5 * (rho[a] + rho[b]))
        halo |= (labels == c) & (rho < border)
    return labels, rho, delta, halo, dc


def _assert_same_as_reference(X, params):
    dp = density_peaks(X, *params)
    labels, rho, delta, halo, dc = reference_density_peaks(X, *params)
    assert dp.dc == dc
    assert np.array_equal(dp.rho, rho)
    assert np.array_equal(dp.labels, labels)
    assert np.allclose(dp.delta, delta, rtol=0, atol=1e-12)
    assert np.array_equal(dp.halo, halo)
    return dp


@pytest.mark.parametrize("seed,n,dim", [(0, 150, 2), (1, 300, 3), (2, 400, 2), (3, 60, 3), (4, 250, 3)])
def test_same_clustering_as_the_quadratic_definition(seed, n, dim):
    rng = np.random.default_rng(seed)
    k = rng.integers(1, 5)
    centres = rng.uniform(-10, 10, (k, dim))
    X = np.concatenate(
        [
            centres[rng.integers(0, k, n - n // 10)] + rng.normal(0, rng.uniform(0.2, 1.5), (n - n // 10, dim)),
            rng.uniform(-15, 15, (n // 10, dim)),
        ]
    )  # clusters + scattered outliers
    X[5] = X[6]  # an exact duplicate point
    params = (0.02, 5.0, 0.5, 0.1) if seed % 2 else (0.03, 2.0, 0.5, 0.5)
    dp = _assert_same_as_reference(X, params)
    assert dp.n_clusters >= 1


@pytest.mark.parametrize(
    "case",
    [
        "lattice",  # many exactly equal distances: every tie rule is exercised
        "collinear",  # zero extent in two of three dimensions: the radius search starts far too small
        "identical",  # every distance 0
        "two_far_blobs",  # the clusters' densest points have their denser point far away
    ],
)
def test_same_clustering_as_the_quadratic_definition_on_awkward_sets(case):
    rng = np.random.default_rng(7)
    if case == "lattice":
        X = np.stack(np.meshgrid(np.arange(21.0), np.arange(12.0)), -1).reshape(-1, 2)
        X = np.concatenate([X, X[:30] + 0.5])
    elif case == "collinear":
        X = np.c_[rng.normal(0, 1, 260), np.zeros(260), np.zeros(260)]
    elif case == "identical":
        X = np.ones((230, 3))
    else:
        X = np.concatenate([rng.normal(0, 0.3, (150, 3)), rng.normal(40, 0.3, (120, 3))])
    for params in ((0.02, 5.0, 0.5, 0.1), (0.03, 2.0, 0.5, 0.5)):
        _assert_same_as_reference(X, params)
