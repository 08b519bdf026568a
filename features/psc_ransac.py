"""PSC-RANSAC: essential-matrix RANSAC, then density-peak clustering of the match displacements.

Our reconstruction of the method of seed paper 001 (after Ma et al.), whose thresholds are not
published; every parameter and the reason for its value is in ``features/README.md``.

0. **Model selection** (:func:`select_model`): RANSAC on the essential matrix (OpenCV, seeded)
   and on the rotation-only model u1 ≈ π(K R K⁻¹ u0); GRIC (Torr 1998) chooses between them,
   with a motion prior from the previous pair (hysteresis on the model, the previous direction
   among E's decompositions). When the rotation wins, the pair is ``pure_rotation``: its
   clustering works on the rotation model's residuals (:func:`_rotation_result`) and stages 2–6
   below do not run.
1. **RANSAC** on the essential matrix; R, t from its decomposition by cheirality (and the prior).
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

This module is the orchestration and the PSC-specific stages; the building blocks live beside
it: :mod:`pairvo.features.two_view` (essential matrix, pose, epipolar distances, depths),
:mod:`pairvo.features.clustering` (density peaks), :func:`pairvo.features.road_plane.fit_ground_plane` (the
support plane) and :class:`pairvo.features.schema.PairStatus`.

All arrays are float64 inside; ``N`` is the number of putative matches.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Annotated

import numpy as np

from pairvo.core.config import Range, check_ranges
from pairvo.core.stats import median

from .clustering import DensityPeaks, density_peaks_capped
from .road_plane import GroundPlane, fit_ground_plane
from .schema import ModelReason, PairStatus, TwoViewModel
from .two_view import (
    EssentialFit,
    EssentialMethod,
    RotationFit,
    bearings,
    derotate,
    eight_point_design,
    essential_from_normal,
    essential_pose,
    essential_poses,
    essential_ransac,
    fit_essential,
    fit_rotation,
    gric_rotation_vs_essential,
    homogeneous,
    refine_pose,
    rotation_from_rays,
    sampson_px,
    signed_epipolar_px,
    triangulate_depths,
)


@dataclass(frozen=True)
class PscConfig:
    """Geometry and PSC parameters (one preset section ``psc:``); see features/README.md."""

    method: EssentialMethod = EssentialMethod.MAGSAC
    threshold_px: Annotated[float, Range(gt=0)] = 1.0  # RANSAC inlier threshold on the epipolar (Sampson) error, px
    confidence: Annotated[float, Range(gt=0, lt=1)] = 0.999  # RANSAC confidence
    max_iters: int = 1000  # RANSAC iteration cap
    #: below: too_few_matches (the 8-point minimum of a 2-view pose)
    min_matches: Annotated[int, Range(ge=5, why="five-point solver")] = 8
    min_inliers: Annotated[int, Range(ge=5, why="five-point solver")] = 8  # below: too_few_inliers
    min_flow_px: float = 0.5  # median |u1 − u0| below: no_motion
    #: rotation-only model: inlier threshold on the transfer error, px
    rotation_threshold_px: Annotated[float, Range(gt=0)] = 2.0
    min_sigma_px: Annotated[float, Range(gt=0)] = 0.2  # floor of the match noise σ (px) the GRIC score divides by
    #: GRIC per match: the previous pair's model stays unless the score is this far against it
    prior_margin: Annotated[float, Range(ge=0)] = 0.2
    #: E: the prior's decomposition wins within this fraction of the top cheirality
    prior_count_margin: Annotated[float, Range(ge=0, lt=1)] = 0.2
    #: E: the prior-guided E wins with at least this fraction more inliers than RANSAC's
    prior_inlier_gain: Annotated[float, Range(ge=0, lt=1)] = 0.05
    enabled: bool = True  # False: plain RANSAC (psc_inlier = ransac_inlier), the baseline
    #: the refit on the PSC inliers is dropped when its median Sampson error there exceeds RANSAC's E's
    #: by more than this fraction (:func:`refit_holds`)
    refit_margin: Annotated[float, Range(ge=0)] = 0.2
    #: the final pose refined on the PSC inliers with a Cauchy loss of this × their robust Sampson
    #: σ (:func:`~pairvo.features.two_view.refine_pose`; 0: not refined) ...
    refine_scale: Annotated[float, Range(ge=0)] = 1.0
    refine_iters: Annotated[int, Range(ge=1)] = 5  # ... in at most this many reweighted Gauss-Newton steps
    #: d_c = this quantile of pairwise distances (Rodriguez & Laio: 1–2 %)
    dc_quantile: Annotated[float, Range(gt=0, lt=0.5)] = 0.02
    center_delta: float = 5.0  # centre / isolated: δ ≥ center_delta · d_c
    center_rho_quantile: float = 0.5  # centre when also ρ ≥ this quantile of ρ
    isolated_rho: float = 0.1  # isolated when δ is high and ρ < isolated_rho (≈ no neighbour within d_c)
    reject_halo: bool = False  # translation stage: also reject halo points (ρ below the border density)
    flow_scale: float = 0.5  # translation stage: weight of log inverse depth against position (image widths)
    min_cluster: int = 8  # clusters smaller than this are not tested (kept)
    bias_z: float = 6.0  # cluster rejected when |mean signed epipolar distance| > bias_z · SE
    bias_px: float = 0.5  # ... and > bias_px pixels
    max_points: int = 500  # DPC on the best-ranked max_points; the rest join their nearest clustered point
    ground_support: bool = True  # support stage: reject clusters floating above the fitted ground plane
    #: ... when their lowest decile is higher than this × the camera's height above it
    support_float: Annotated[float, Range(gt=0)] = 0.36
    support_min_points: Annotated[int, Range(ge=1)] = 5  # clusters smaller than this are not support-tested
    #: ... or sinks below −max(this, sink_k·σ_ground) camera heights (0: off)
    support_sink: Annotated[float, Range(ge=0)] = 0.15
    support_sink_k: float = 4.0  # σ_ground: robust spread of the plane inliers' heights
    #: ground-plane RANSAC inlier band, × the camera's height above the plane
    ground_tol: Annotated[float, Range(gt=0)] = 0.05
    ground_max_tilt_deg: float = 20.0  # the plane's normal within this of the camera's down axis
    #: fewer ground candidates or plane inliers: no plane, no support test
    ground_min_points: Annotated[int, Range(ge=3)] = 12
    ground_rows: Annotated[float, Range(ge=0, lt=1)] = 0.2  # candidates: rows below horizon + this × (bottom − horizon)

    def __post_init__(self):
        object.__setattr__(self, "method", EssentialMethod(self.method))
        check_ranges(self)


def _cluster(X: np.ndarray, conf: PscConfig) -> DensityPeaks:
    """DPC of X (N, D) with the preset's parameters, on the first ``max_points`` rows (best-ranked matches)."""
    return density_peaks_capped(
        X, conf.max_points, conf.dc_quantile, conf.center_delta, conf.center_rho_quantile, conf.isolated_rho
    )


def _fit_essential(
    u0: np.ndarray, u1: np.ndarray, K: np.ndarray, conf: PscConfig, seed: int, prior_t: np.ndarray | None = None
) -> EssentialFit | None:
    """:func:`~pairvo.features.two_view.fit_essential` with the preset's estimator settings."""
    return fit_essential(
        u0,
        u1,
        K,
        seed,
        conf.method,
        conf.threshold_px,
        conf.confidence,
        conf.max_iters,
        prior_t=prior_t,
        prior_margin=conf.prior_count_margin,
    )


@dataclass(frozen=True)
class MotionPrior:
    """A pair's own two-view evidence, before any prior: the model its GRIC score chose (or the
    only one it had) and, for E, the decomposition R (3, 3), t (3,) its cheirality count chose
    for its RANSAC essential matrix (E's convention, X1 = R·X0 + t). The next pair's prior
    (:func:`select_model`). Built only from the pair's matches and seed, never from the prior the
    pair itself got, so a batch chunk that starts mid-sequence recomputes it from one pair
    (streaming equals offline)."""

    model: TwoViewModel
    t: np.ndarray | None = None
    R: np.ndarray | None = None


@dataclass
class ModelSelection:
    """What :func:`select_model` chose: ``model`` (None: neither model has a solution), ``reason``,
    ``score`` (GRIC_E − GRIC_R per counted match, NaN without both models), the E ``fit`` (its pose
    under the prior; None without one), the ``rotation`` fit and ``evidence`` (the next pair's prior)."""

    model: TwoViewModel | None
    reason: ModelReason | None
    score: float
    fit: EssentialFit | None
    rotation: RotationFit | None
    evidence: MotionPrior | None


def _prior_guided_essential(
    u0: np.ndarray,
    u1: np.ndarray,
    K: np.ndarray,
    conf: PscConfig,
    seed: int,
    found: tuple[np.ndarray, np.ndarray],
    prior: MotionPrior,
) -> tuple[tuple[np.ndarray, np.ndarray], bool]:
    """RANSAC's essential matrix ``found`` (E, inliers) or the prior's: E_p = [t]×R of the previous
    pair selects its inliers (Sampson < ``threshold_px``), E is re-estimated on them (same
    estimator and seed), and that E is taken when its inliers on all matches are at least
    ``prior_inlier_gain`` more than RANSAC's (the previous E must already explain that many). Near-
    degenerate motion (slow forward driving with yaw) has a second basin, sideways translation
    plus a compensating yaw, that RANSAC sometimes falls into; the previous pair's motion starts in
    the right one. Only where the evidence says so: taken within a margin *below* RANSAC's count
    (5 %), the guided E won on most pairs and carried each pair's rotation error into the next,
    doubling the accumulated yaw error on rendered park and night test sequences (r_err 2.96 →
    4.56 and 3.56 → 4.64 °/100 m). → ((E, inliers), prior_used)."""
    assert prior.R is not None and prior.t is not None
    Ki = np.linalg.inv(K)
    x0, x1 = (homogeneous(u0) @ Ki.T)[:, :2], (homogeneous(u1) @ Ki.T)[:, :2]
    f, thr = float(K[0, 0]), conf.threshold_px
    n_ransac = int((sampson_px(found[0], x0, x1, f) < thr).sum())
    seeds = sampson_px(np.cross(np.eye(3), prior.t) @ prior.R, x0, x1, f) < thr
    if seeds.sum() < max(conf.min_inliers, (1 + conf.prior_inlier_gain) * n_ransac):
        return found, False
    guided = essential_ransac(
        u0[seeds], u1[seeds], K, seed, conf.method, conf.threshold_px, conf.confidence, conf.max_iters
    )
    if guided is None:
        return found, False
    inliers = sampson_px(guided[0], x0, x1, f) < thr
    if inliers.sum() < (1 + conf.prior_inlier_gain) * n_ransac:
        return found, False
    return (guided[0], inliers), True


def select_model(
    u0: np.ndarray, u1: np.ndarray, K: np.ndarray, conf: PscConfig, seed: int, prior: MotionPrior | None = None
) -> ModelSelection:
    """Fit E and the rotation-only model to the matches u0, u1 (N, 2) and choose one.

    Score: Torr's GRIC (:func:`~pairvo.features.two_view.gric_rotation_vs_essential`) with the noise σ
    estimated from E's Sampson errors (1.4826 · median, floored at ``min_sigma_px``); rotation
    wins when the score is > 0. With a ``prior`` the previous pair's model is kept unless the score
    is against it by more than ``prior_margin`` (hysteresis: a creeping or panning camera does not
    flip model every pair), and E's decomposition nearest the prior's direction is taken within
    ``prior_count_margin`` of the best cheirality count. A model without a solution (no E, or E
    with fewer than 5 points in front: no parallax; a rotation fit with fewer than ``min_inliers``
    inliers) leaves the other as the only model."""
    f = float(K[0, 0])
    found = essential_ransac(u0, u1, K, seed, conf.method, conf.threshold_px, conf.confidence, conf.max_iters)
    rot = fit_rotation(u0, u1, K, seed, conf.rotation_threshold_px)
    if rot is not None and rot.inliers.sum() < conf.min_inliers:
        rot = None
    prior_t = prior.t if prior is not None and prior.model is TwoViewModel.ESSENTIAL else None
    fit = raw_fit = None
    if found is not None:
        # the evidence (no prior) and RANSAC's E under the prior, from one triangulation
        raw_fit, fit = essential_poses(
            found[0], found[1], u0, u1, K, (None, prior_t), prior_margin=conf.prior_count_margin
        )
        if prior_t is not None and prior is not None and prior.R is not None:
            chosen, guided = _prior_guided_essential(u0, u1, K, conf, seed, found, prior)
            if guided:  # the guided E's pose, when it has one (else RANSAC's)
                guided_fit = essential_pose(
                    chosen[0], chosen[1], u0, u1, K, prior_t=prior_t, prior_margin=conf.prior_count_margin
                )
                if guided_fit is not None:
                    fit = dataclasses.replace(guided_fit, dir_prior=True)
    score = float("nan")
    if found is not None and rot is not None:
        Ki = np.linalg.inv(K)
        x0, x1 = (homogeneous(u0) @ Ki.T)[:, :2], (homogeneous(u1) @ Ki.T)[:, :2]
        sampson = sampson_px(found[0], x0, x1, f)
        sigma = max(conf.min_sigma_px, 1.4826 * float(median(sampson)))
        score = gric_rotation_vs_essential(sampson, rot.residual_px, sigma)[0]

    def own(model: TwoViewModel) -> MotionPrior:  # the pair's evidence, prior-free: RANSAC's E and the score
        if model is TwoViewModel.ROTATION or raw_fit is None:
            return MotionPrior(model)
        return MotionPrior(model, raw_fit.t, raw_fit.R)

    if fit is None and rot is None:
        return ModelSelection(None, None, score, None, None, None)
    if rot is None or not np.isfinite(score):  # one model only: E with a pose, or the rotation
        model = TwoViewModel.ROTATION if fit is None else TwoViewModel.ESSENTIAL
        raw = TwoViewModel.ROTATION if raw_fit is None else TwoViewModel.ESSENTIAL
        return ModelSelection(model, ModelReason.ONLY_MODEL, score, fit, rot, own(raw))
    raw = TwoViewModel.ROTATION if score > 0 or raw_fit is None else TwoViewModel.ESSENTIAL
    threshold = 0.0 if prior is None else (-1 if prior.model is TwoViewModel.ROTATION else 1) * conf.prior_margin
    model = TwoViewModel.ROTATION if score > threshold else TwoViewModel.ESSENTIAL
    reason = ModelReason.SCORE if model is raw else ModelReason.PRIOR
    if fit is None and model is TwoViewModel.ESSENTIAL:  # E has no pose (no parallax): the rotation is left
        model, reason = TwoViewModel.ROTATION, ModelReason.ONLY_MODEL
    return ModelSelection(model, reason, score, fit, rot, own(raw))


@dataclass
class PscResult:
    """Per-match outcome (N,) and the final pose.

    ``ransac_inlier``, ``psc_inlier`` bool; ``rot_cluster`` (rotation stage) and ``cluster``
    (translation stage) int16, −1 for isolated/halo/not clustered; ``sampson`` float32 px under
    the final E. ``fit``: the pose from the PSC inliers (None when the status is not OK);
    ``ransac_fit``: the pose from plain RANSAC; ``rotation``: R of a PURE_ROTATION pair (E's
    convention, X1 = R·X0), whose ``ransac_inlier`` are the rotation model's inliers.
    ``model``, ``model_reason``, ``model_score``: the model selection (:func:`select_model`; None
    and NaN before it ran); ``evidence``: the next pair's motion prior (None without a model)."""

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
    ground_plane: GroundPlane | None = None
    model: TwoViewModel | None = None
    model_reason: ModelReason | None = None
    model_score: float = float("nan")
    evidence: MotionPrior | None = None


def _log_inverse_depth(u1: np.ndarray, flow: np.ndarray, E: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N,) log(|f| / |u1 − e|), centred on its median: the de-rotated flow length over the
    distance to the epipole e of image 1, ∝ t_z / Z for static points (scale-free)."""
    e = np.linalg.svd(E.T)[2][-1]  # left null vector: epipole in image 1
    e = K @ e
    if abs(e[2]) > 1e-9 * np.linalg.norm(e):
        r = np.linalg.norm(u1 - e[:2] / e[2], axis=1)
    else:  # epipole at infinity (sideways motion)
        r = np.ones(len(u1))
    q = np.log(np.maximum(np.linalg.norm(flow, axis=1), 1e-3) / np.maximum(r, 1.0))
    return q - median(q)


def _test_clusters(
    labels: np.ndarray,
    x0: np.ndarray,
    x1: np.ndarray,
    behind: np.ndarray,
    f: float,
    conf: PscConfig,
    already: np.ndarray | None = None,
) -> np.ndarray:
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
    tested = [
        c
        for c in range(n_labels)
        if conf.min_cluster <= sizes[c] and 2 * sizes[c] < len(labels) and len(labels) - sizes[c] >= 8
    ]
    if not tested:
        return bad
    A, T0, T1 = eight_point_design(x0, x1)
    M = A.T @ A
    failing = []  # (strength, cluster): strength > 1 means the cluster fails its test
    for c in tested:
        m = labels == c
        n = int(sizes[c])
        Ac = A[m]
        E = essential_from_normal(M - Ac.T @ Ac, T0, T1)
        d = signed_epipolar_px(E, x0, x1, f)
        r = d[m]
        mean, se = abs(float(r.mean() - median(d[~m]))), float(r.std(ddof=1)) / np.sqrt(n)
        strength = max(
            min(mean / max(conf.bias_z * se, 1e-12), mean / max(conf.bias_px, 1e-12)), 2.0 * behind[m].mean()
        )
        if strength > 1.0:
            failing.append((strength, c))
    return bad | _reject_strongest(labels, failing, already)


def _unsupported_clusters(
    labels: np.ndarray,
    X: np.ndarray,
    v0: np.ndarray,
    cy: float,
    plane: GroundPlane,
    conf: PscConfig,
    already: np.ndarray,
) -> np.ndarray:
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
        if m.sum() < conf.support_min_points or median(v0[m]) <= cy:
            continue
        low = np.quantile(h[m], 0.1)
        sunk = sink_ok and low < -max(conf.support_sink, conf.support_sink_k * spread)
        if (low > conf.support_float or sunk) and m.sum() <= budget:
            bad |= m
            budget -= int(m.sum())
    return bad


def _reject_strongest(labels: np.ndarray, failing: list[tuple[float, int]], already: np.ndarray) -> np.ndarray:
    """(N,) bool: the ``failing`` clusters' members ((strength, cluster label) pairs), strongest
    first, while the rejected points (``already`` (N,) ones included) stay under half: the
    dominant-motion assumption (in a sharp turn every cluster may fail its test)."""
    bad = np.zeros(len(labels), bool)
    budget = (len(labels) - 1) // 2 - int(already.sum())
    for _, c in sorted(failing, key=lambda sc: (-sc[0], sc[1])):
        m = (labels == c) & ~already
        if m.sum() <= budget:
            bad |= m
            budget -= int(m.sum())
    return bad


def _biased_clusters(labels: np.ndarray, residual: np.ndarray, conf: PscConfig, already: np.ndarray) -> np.ndarray:
    """(N,) bool: members of clusters of the rotation model's residual vectors ``residual`` (N, 2)
    px whose mean residual is significantly off the rest's median (> ``bias_z`` · SE and >
    ``bias_px``): an object moving by a few pixels that passed the rotation model's threshold.
    Obeys the same majority budget as :func:`_test_clusters`."""
    failing = []
    for c in range(int(labels.max()) + 1 if len(labels) else 0):
        m = labels == c
        n = int(m.sum())
        if n < conf.min_cluster or 2 * n >= len(labels):
            continue
        off = float(np.linalg.norm(residual[m].mean(0) - np.median(residual[~m], 0)))
        se = float(np.linalg.norm(residual[m].std(0, ddof=1))) / np.sqrt(n)
        strength = min(off / max(conf.bias_z * se, 1e-12), off / max(conf.bias_px, 1e-12))
        if strength > 1.0:
            failing.append((strength, c))
    return _reject_strongest(labels, failing, already)


def _rotation_result(
    out: PscResult, u0: np.ndarray, u1: np.ndarray, K: np.ndarray, rot: RotationFit, conf: PscConfig
) -> PscResult:
    """Finish ``out`` as a ``pure_rotation`` pair: the rotation model's inliers, density-peak
    clustering of their residual vectors u1 − π(K R K⁻¹ u0) (isolated points and clusters off
    the rest: :func:`_biased_clusters`, rejected), then R refitted on the PSC inliers (the
    least-squares rotation of their rays)."""
    out.ransac_inlier = rot.inliers.copy()
    keep = rot.inliers.copy()
    if conf.enabled:
        idx = np.nonzero(rot.inliers)[0]
        residual = u1[idx] - derotate(u0[idx], rot.R, K)
        s1 = _cluster(residual, conf)
        bad = (s1.labels < 0) | _biased_clusters(s1.labels, residual, conf, already=s1.labels < 0)
        keep[idx[bad]] = False
        out.rot_cluster[idx] = s1.labels
        out.n_clusters = s1.n_clusters
        out.n_rejected_clusters = len(np.unique(s1.labels[bad & (s1.labels >= 0)]))
    out.psc_inlier = keep
    if keep.sum() < conf.min_inliers:
        out.status = PairStatus.TOO_FEW_INLIERS
        return out
    out.status = PairStatus.PURE_ROTATION
    out.rotation = rotation_from_rays(bearings(u0[keep], K), bearings(u1[keep], K))
    return out


def _psc_stages(
    out: PscResult, u0: np.ndarray, u1: np.ndarray, K: np.ndarray, fit: EssentialFit, conf: PscConfig, seed: int
) -> np.ndarray:
    """Stages 2–5 on the RANSAC inliers of ``fit``: the (N,) PSC inliers; fills ``out``'s clusters."""
    Ki = np.linalg.inv(K)
    x0, x1 = (homogeneous(u0) @ Ki.T)[:, :2], (homogeneous(u1) @ Ki.T)[:, :2]
    f = float(K[0, 0])
    keep = fit.inliers.copy()
    idx = np.nonzero(fit.inliers)[0]
    rot_flow = derotate(u0[idx], fit.R, K)
    flow = u1[idx] - rot_flow  # de-rotated (translational) flow
    rot_dominated = median(np.linalg.norm(rot_flow - u0[idx], axis=1)) > median(np.linalg.norm(flow, axis=1))
    # translation stage: position and inverse-depth proxy |f| / |u1 − e| (∝ t_z / Z)
    width = max(float(np.ptp(u0[:, 0])), 1.0)
    s2 = _cluster(
        np.concatenate([u0[idx] / width, conf.flow_scale * _log_inverse_depth(u1[idx], flow, fit.E, K)[:, None]], 1),
        conf,
    )
    z0, z1 = triangulate_depths(fit.R, fit.t, x0[idx], x1[idx])
    behind = (z0 <= 0) | (z1 <= 0)
    bad = _test_clusters(s2.labels, x0[idx], x1[idx], behind, f, conf, already=s2.labels < 0)
    if rot_dominated:
        # rotation stage: raw displacements; all static points share about one offset. Under
        # forward motion raw offsets spread with depth and the stage means nothing: skipped
        s1 = _cluster(u1[idx] - u0[idx], conf)
        bad |= (s1.labels < 0) | _test_clusters(
            s1.labels, x0[idx], x1[idx], behind, f, conf, already=bad | (s2.labels < 0) | (s1.labels < 0)
        )
        out.rot_cluster[idx] = s1.labels
    if conf.ground_support:
        # support stage: triangulated points (camera 0, unit baseline); ground candidates are
        # the lower rows below the horizon (``ground_rows``), in front of both cameras
        X = np.concatenate([x0[idx], np.ones((len(idx), 1))], 1) * z0[:, None]
        v = u0[idx, 1]
        h_img = float(np.ptp(u0[:, 1])) + 1.0
        cand = (v > K[1, 2] + conf.ground_rows * (h_img - K[1, 2])) & ~behind & (z0 < 1e3)
        plane = fit_ground_plane(X[cand], seed, conf.ground_tol, conf.ground_max_tilt_deg, conf.ground_min_points)
        if plane is not None:
            out.ground_plane = plane
            bad |= _unsupported_clusters(s2.labels, X, v, float(K[1, 2]), plane, conf, already=bad | (s2.labels < 0))
    reject = (s2.labels < 0) | bad
    if conf.reject_halo:
        reject |= s2.halo
    keep[idx[reject]] = False
    out.cluster[idx] = np.where(s2.halo | (s2.labels < 0), -1, s2.labels)
    out.n_clusters = s2.n_clusters
    out.n_rejected_clusters = len(np.unique(s2.labels[bad & (s2.labels >= 0)]))
    return keep


def refit_holds(
    E_refit: np.ndarray, E_ransac: np.ndarray, x0: np.ndarray, x1: np.ndarray, f: float, margin: float
) -> bool:
    """Whether the refit essential matrix (3, 3) explains the points it was fitted to, x0 → x1
    (N, 2, normalised), about as well as RANSAC's: its median Sampson error (px at focal length
    ``f``) at most (1 + ``margin``) × RANSAC's. A refit on the PSC inliers should only polish
    RANSAC's model; on rendered park and night it now and then lands on another solution instead
    (1.8–3.9° of rotation error where RANSAC's had 0.03–0.12°, with a median Sampson error 1.4–2.7×
    RANSAC's on the same points; features/README.md)."""
    refit = float(median(sampson_px(E_refit, x0, x1, f)))
    return refit <= (1.0 + margin) * float(median(sampson_px(E_ransac, x0, x1, f)))


def psc_ransac(
    u0: np.ndarray,
    u1: np.ndarray,
    K: np.ndarray,
    conf: PscConfig,
    seed: int = 0,
    prior: MotionPrior | None = None,
    refine_on: np.ndarray | None = None,
) -> PscResult:
    """Classify N pixel matches u0 → u1 (N, 2) and estimate the pose, with the previous pair's
    ``prior`` (:class:`MotionPrior`, None for the first pair). ``refine_on`` (N,) bool: the matches
    the final pose refinement may use (None: all PSC inliers); the camera's own vehicle in view is
    left out there, since its matches do not move and pull the refined rotation toward none. Never
    raises on degenerate input: the status says what went wrong."""
    u0, u1 = np.asarray(u0, np.float64).reshape(-1, 2), np.asarray(u1, np.float64).reshape(-1, 2)
    n = len(u0)
    none = np.zeros(n, bool)
    out = PscResult(
        PairStatus.OK,
        none.copy(),
        none.copy(),
        np.full(n, -1, np.int16),
        np.full(n, -1, np.int16),
        np.full(n, np.nan, np.float32),
    )
    if n < conf.min_matches:
        out.status = PairStatus.TOO_FEW_MATCHES
        return out
    if median(np.linalg.norm(u1 - u0, axis=1)) < conf.min_flow_px:
        out.status = PairStatus.NO_MOTION
        return out
    sel = select_model(u0, u1, K, conf, seed, prior)
    out.model, out.model_reason, out.model_score, out.evidence = sel.model, sel.reason, sel.score, sel.evidence
    if sel.model is TwoViewModel.ROTATION:
        assert sel.rotation is not None  # select_model chooses rotation only with a rotation fit
        return _rotation_result(out, u0, u1, K, sel.rotation, conf)
    fit = sel.fit
    if fit is None:
        out.status = PairStatus.DEGENERATE
        return out
    out.ransac_fit = fit
    out.ransac_inlier = fit.inliers.copy()
    if fit.inliers.sum() < conf.min_inliers:
        out.status = PairStatus.TOO_FEW_INLIERS
        return out
    keep = _psc_stages(out, u0, u1, K, fit, conf, seed) if conf.enabled else fit.inliers.copy()
    out.psc_inlier = keep
    if keep.sum() < conf.min_inliers:
        out.status = PairStatus.TOO_FEW_INLIERS
        return out
    Ki = np.linalg.inv(K)
    x0, x1 = (homogeneous(u0) @ Ki.T)[:, :2], (homogeneous(u1) @ Ki.T)[:, :2]
    if conf.enabled:  # refit on the inliers even when PSC rejected none: cleaner than RANSAC's own model
        prior_t = prior.t if prior is not None and prior.model is TwoViewModel.ESSENTIAL else None
        final = _fit_essential(u0[keep], u1[keep], K, conf, seed, prior_t)
        if final is None:
            if sel.rotation is None:
                out.status = PairStatus.DEGENERATE
                return out
            # E's refit has no pose (no parallax on the inliers): the rotation model is what is left
            out.model, out.model_reason = TwoViewModel.ROTATION, ModelReason.ONLY_MODEL
            out.psc_inlier, out.rot_cluster[:], out.cluster[:], out.n_clusters = none.copy(), -1, -1, 0
            return _rotation_result(out, u0, u1, K, sel.rotation, conf)
        if not refit_holds(final.E, fit.E, x0[keep], x1[keep], float(K[0, 0]), conf.refit_margin):
            final = fit  # the refit found another solution, one that explains its own points worse
        final = dataclasses.replace(final, inliers=keep.copy())  # the refit is for the pose only
        use = keep if refine_on is None else keep & np.asarray(refine_on, bool)
        if conf.refine_scale > 0 and use.sum() >= conf.min_inliers:
            R, t, E = refine_pose(
                final.R, final.t, x0[use], x1[use], float(K[0, 0]), conf.refine_scale, iters=conf.refine_iters
            )
            final = dataclasses.replace(final, R=R, t=t, E=E)
    else:
        final = fit
    out.fit = final
    out.sampson = sampson_px(final.E, x0, x1, float(K[0, 0])).astype(np.float32)
    return out
