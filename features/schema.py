"""The two Parquet tables of a feature dataset, their schema version, and :class:`PairStatus`
(what happened to a pair: the ``status`` column, used by every stage after extraction).

``matches``: one row per matched point (a token of a pair's "sentence").
``pairs``: one row per frame pair t → t+1 (a sentence).
``scenario`` and ``sequence`` are not stored in the files: they are the Hive partition keys
of the path (``.../scenario=<s>/sequence=<q>/part-<k>.parquet``) and come back as columns when
the table is opened with :func:`pairvo.features.pair_tables.open_table`.
Pose convention: the essential-matrix motion and the ground truth are both the relative motion
``T_t⁻¹ · T_{t+1}`` (frame t+1 expressed in frame t's camera axes: x right, y down, z forward);
``e_t*`` is a unit vector (monocular scale is unknown), ``gt_t*`` is in metres.
"""

from __future__ import annotations

from enum import Enum

import pyarrow as pa

#: bumped whenever a column is added, removed or changes meaning
SCHEMA_VERSION = 5  # 2: road-plane cue columns, fx, camera_height, road_inlier; 3: per-frame illumination;
# 4: two-view model selection (model, model_reason, model_score, dir_prior, prior_model; pure_rotation pairs carry
# the rotation-only model's inliers); 5: the photometric road sweep (road_photo_step/dist/sigma 0-2)

F32, I16, I32 = pa.float32(), pa.int16(), pa.int32()


class TwoViewModel(str, Enum):
    """The two-view model a pair's geometry comes from (the pairs table's ``model``)."""

    ESSENTIAL = "essential"  # E (5 dof): rotation and translation direction
    ROTATION = "rotation"  # rotation only (3 dof), u1 ≈ π(K R K⁻¹ u0): no parallax, no direction


class ModelReason(str, Enum):
    """Why a pair's ``model`` won (the pairs table's ``model_reason``; features/README.md)."""

    SCORE = "score"  # the GRIC score alone
    PRIOR = "prior"  # the score was within the prior margin and the previous pair's model was kept
    ONLY_MODEL = "only_model"  # the other model had no solution (no E, or E without a pose)


class PairStatus(str, Enum):
    """What happened to one frame pair (the pairs table's ``status``). Only ``OK`` has an
    essential-matrix pose; ``PURE_ROTATION`` has a rotation (the rotation-only model's) and no
    translation direction (the pairs table's ``model`` / ``model_reason`` say why)."""

    OK = "ok"
    TOO_FEW_MATCHES = "too_few_matches"  # fewer than ``min_matches`` putative matches
    NO_MOTION = "no_motion"  # median flow below ``min_flow_px``: nothing to estimate
    PURE_ROTATION = "pure_rotation"  # the rotation-only model was chosen: translation direction unobservable
    DEGENERATE = "degenerate"  # the estimators failed (OpenCV assertion, no solution, no model)
    TOO_FEW_INLIERS = "too_few_inliers"  # fewer than ``min_inliers`` survive RANSAC / PSC
    UNREADABLE_FRAME = "unreadable_frame"  # one of the two images could not be decoded
    FRAME_SIZE_MISMATCH = "frame_size_mismatch"  # one of the two images differs in size from the sequence's first


MATCHES = pa.schema(
    [
        ("pair", I32),  # index t of the pair t → t+1 (= frame index of the first frame)
        ("rank", I32),  # order of the match within the pair: by Lowe ratio, best first
        ("u0", F32),
        ("v0", F32),
        ("u1", F32),
        ("v1", F32),  # pixels in frame t and t+1
        ("x0", F32),
        ("y0", F32),
        ("x1", F32),
        ("y1", F32),  # normalised camera coordinates K⁻¹·(u, v, 1)
        ("distance", F32),  # descriptor distance (L2 for SIFT, Hamming for ORB/AKAZE)
        ("ratio", F32),  # Lowe ratio d1 / d2
        ("size0", F32),
        ("angle0", F32),
        ("response0", F32),
        ("octave0", I16),
        ("size1", F32),
        ("angle1", F32),
        ("response1", F32),
        ("octave1", I16),
        ("rot_cluster", I16),  # PSC rotation-stage cluster (−1 isolated, or not run: forward motion)
        ("cluster", I16),  # PSC translation-stage cluster (−1 halo/isolated/not clustered)
        ("ransac_inlier", pa.bool_()),
        ("psc_inlier", pa.bool_()),
        ("sampson", F32),  # Sampson error in pixels under the final E (NaN without a pose)
        ("is_static", pa.bool_()),  # synthetic sources: both keypoints on the static world; else null
        ("road_inlier", pa.bool_()),  # an inlier of the pair's road plane (pairvo.features.road_plane)
    ]
)

PAIRS = pa.schema(
    [
        ("pair", I32),
        ("frame0", I32),
        ("frame1", I32),
        ("t0", pa.float64()),
        ("t1", pa.float64()),  # timestamps, s (float64: epoch-sized values)
        ("split", pa.string()),  # train / val / test for synthetic sources, null otherwise
        ("status", pa.string()),  # a PairStatus value (above)
        ("n_kp0", I32),
        ("n_kp1", I32),
        ("n_matches", I32),
        ("n_ransac_inliers", I32),
        ("n_psc_inliers", I32),
        ("n_clusters", I16),
        ("n_rejected_clusters", I16),
        ("e_rx", F32),
        ("e_ry", F32),
        ("e_rz", F32),  # rotation vector (rad) from the PSC inliers
        ("e_tx", F32),
        ("e_ty", F32),
        ("e_tz", F32),  # unit translation direction from the PSC inliers
        ("median_flow", F32),  # median |u1 − u0| over the matches, px
        # two-view model selection (pairvo.features.psc_ransac; null/NaN before it: too few matches, no motion):
        # the model chosen (TwoViewModel), why (ModelReason), GRIC_E − GRIC_R per counted match
        # (> 0 favours rotation only), whether E's decomposition was the motion prior's choice over
        # the cheirality count's winner, and the prior's model (the previous pair's own evidence)
        ("model", pa.string()),
        ("model_reason", pa.string()),
        ("model_score", F32),
        ("dir_prior", pa.bool_()),
        ("prior_model", pa.string()),
        ("brightness0", F32),
        ("brightness1", F32),  # mean intensity 0–255
        ("blur0", F32),
        ("blur1", F32),  # variance of the Laplacian
        # illumination normalisation each frame got before detection (pairvo.features.detect; chosen per
        # frame by ``normalise: auto``): the method, its CLAHE clip limit and pre-blur σ (0 when not
        # applied), and the statistics the choice looked at: noise σ and 2–98 % range, DN
        ("norm0", pa.string()),
        ("norm1", pa.string()),
        ("norm_clip0", F32),
        ("norm_clip1", F32),
        ("norm_sigma0", F32),
        ("norm_sigma1", F32),
        ("noise0", F32),
        ("noise1", F32),
        ("range0", F32),
        ("range1", F32),
        ("gt_tx", F32),
        ("gt_ty", F32),
        ("gt_tz", F32),  # ground-truth relative translation, m
        ("gt_rx", F32),
        ("gt_ry", F32),
        ("gt_rz", F32),  # ground-truth relative rotation vector, rad
        ("speed", F32),  # ground-truth speed m/s (|gt_t| / (t1 − t0), or the source's label)
        ("fx", F32),  # focal length of the pair's images, px (pixel columns / fx are resolution-free)
        ("camera_height", F32),  # true camera height above the road, m (rendered sources); null otherwise
        # road-plane cue (pairvo.features.road_plane), NaN/null without a plane: the plane n·X = d fitted to the
        # PSC inliers, lengths in steps, so step / camera height = road_inv_d = 1 / d
        ("road_nx", F32),
        ("road_ny", F32),
        ("road_nz", F32),  # unit normal, pointing down
        ("road_inv_d", F32),
        ("road_n_inliers", I32),
        ("road_n_candidates", I32),  # plane inliers; matches in the road region
        ("road_spread", F32),  # robust spread of the inliers' relative depth residual
        # weighted inlier moments A = Σ w²x̃x̃ᵀ (upper triangle), b = Σ w²s·x̃: refit for another normal
        ("road_a_xx", F32),
        ("road_a_xy", F32),
        ("road_a_x1", F32),
        ("road_a_yy", F32),
        ("road_a_y1", F32),
        ("road_a_11", F32),
        ("road_b_x", F32),
        ("road_b_y", F32),
        ("road_b_1", F32),
        # the photometric sweep of the road patch (pairvo.features.road_photometric), per ground-distance bin:
        # the planar step in camera heights, the bin's median ground distance (camera heights), the
        # step's log uncertainty; NaN/null where a bin measured nothing
        *((f"road_photo_{what}{b}", F32) for b in range(3) for what in ("step", "dist", "sigma")),
    ]
)

TABLES = {"matches": MATCHES, "pairs": PAIRS}
