"""The per-pair computation, shared by the batch job and the streaming inference.

Each frame is decoded and described once (:func:`describe_frame` → :class:`FrameFeatures`);
a pair is matched from two cached frames (:func:`match_pair` → :class:`PairResult`), so a
streaming caller keeps only the previous frame's features (:class:`PairStream`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pairvo.core.config import Located, build, to_plain
from pairvo.core.config import fingerprint as config_fingerprint
from pairvo.core.geometry import invert_pose, matrix_to_rotvec, pose_to_6dof
from pairvo.core.stats import median
from pairvo.core.timing import StageClock, timed

from .body_mask import BodyMask
from .detect import (
    DetectConfig,
    FrameStats,
    IlluminationChooser,
    Keypoints,
    Normalise,
    blur_score,
    detect_and_describe,
    frame_stats,
    make_detector,
    normalise_illumination,
)
from .match import MatchConfig, match_descriptors
from .psc_ransac import MotionPrior, PscConfig, PscResult, psc_ransac
from .road_photometric import photometric_road
from .road_plane import RoadPlaneConfig, fit_road_plane, moments_to_columns, motion_normals
from .schema import MATCHES, PAIRS, SCHEMA_VERSION, PairStatus


@dataclass(frozen=True)
class FeatureConfig:
    """Everything that decides the content of a pair: a preset (``configs/extract/*.yaml``)."""

    name: str = "sift"
    detect: DetectConfig = field(default_factory=DetectConfig)
    match: MatchConfig = field(default_factory=MatchConfig)
    psc: PscConfig = field(default_factory=PscConfig)
    road: RoadPlaneConfig = field(default_factory=RoadPlaneConfig)
    seed: int = 0  # RANSAC seed; pair t uses seed · 1 000 003 + t

    def __post_init__(self):
        # a preset may spell them loosely (a number as name, "3" as seed): one type downstream
        object.__setattr__(self, "name", str(self.name))
        object.__setattr__(self, "seed", int(self.seed))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str | Path = "<config>") -> FeatureConfig:
        """Build from a preset mapping: a :class:`~pairvo.core.config.Located` one (``configs.load_config``)
        or a plain one (a manifest's ``config``, a model's metadata). The preset's ``job:`` section
        is not part of it; a missing ``name`` is "custom", an empty section takes its defaults.
        Unknown keys and bad choices are a ConfigError naming ``source`` (with the line, for a
        Located mapping) and the closest valid key."""
        if isinstance(d, Mapping):
            d = _preset_defaults(d)
        return build(cls, d, str(source), ignore=("job",))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping (enums as their values) that :meth:`from_dict` turns back into this config."""
        plain = to_plain(self)
        return {"name": plain.pop("name"), "seed": plain.pop("seed"), **plain}

    def fingerprint(self, **extra: Any) -> str:
        """16 hex digits over the content-deciding config, the schema version and ``extra``
        (the job adds its chunk size). The preset's name does not count."""
        d = self.to_dict()
        d.pop("name")
        d.update(schema_version=SCHEMA_VERSION, **extra)
        return config_fingerprint(d, digits=16)


_SECTIONS = ("detect", "match", "psc", "road")


def _preset_defaults(d: Mapping[str, Any]) -> Located:
    """``d`` with ``name`` defaulted to "custom" and empty (null) sections dropped, its file and lines kept."""
    out = Located(
        {k: v for k, v in d.items() if not (k in _SECTIONS and v is None)},
        getattr(d, "source", None),
        getattr(d, "lines", None),
        getattr(d, "line", None),
    )
    out.setdefault("name", "custom")
    return out


@dataclass
class FrameFeatures:
    """One described frame. ``kp``: its keypoints and descriptors (empty when unreadable);
    ``pose`` (4, 4) camera-to-world or None; ``object_ids`` (H, W) uint16 truth map of a
    synthetic source (0 = static world) or None; ``error``: why the image could not be read;
    ``normalise``: the illumination normalisation applied before detection, ``stats`` the raw
    frame's statistics that chose it (None when unreadable)."""

    index: int
    timestamp: float
    kp: Keypoints
    blur: float = float("nan")
    pose: np.ndarray | None = None
    speed: float | None = None
    object_ids: np.ndarray | None = None
    error: str | None = None
    normalise: Normalise | None = None
    stats: FrameStats | None = None
    #: the raw (H, W) uint8 frame, kept for the photometric road sweep (None when unreadable)
    image: np.ndarray | None = field(default=None, repr=False)

    @property
    def readable(self) -> bool:
        return self.error is None

    @property
    def brightness(self) -> float:
        """Mean intensity of the raw frame, 0–255 (NaN when unreadable)."""
        return float("nan") if self.stats is None else self.stats.brightness

    def illumination_columns(self, suffix: str, conf: DetectConfig) -> dict[str, Any]:
        """The pairs-table illumination columns of this frame (``suffix`` "0" or "1")."""
        if self.normalise is None or self.stats is None:
            return {}
        clahe = self.normalise in (Normalise.CLAHE, Normalise.BLUR_CLAHE, Normalise.DENOISE_CLAHE)
        return {
            f"norm{suffix}": self.normalise.value,
            f"norm_clip{suffix}": conf.clahe_clip if clahe else 0.0,
            f"norm_sigma{suffix}": conf.blur_sigma if self.normalise is Normalise.BLUR_CLAHE else 0.0,
            f"noise{suffix}": self.stats.noise,
            f"range{suffix}": self.stats.dynamic_range,
        }


def describe_frame(
    image: np.ndarray | None,
    conf: FeatureConfig,
    index: int = 0,
    timestamp: float = 0.0,
    pose: np.ndarray | None = None,
    speed: float | None = None,
    object_ids: np.ndarray | None = None,
    error: str | None = None,
    detector: cv2.Feature2D | None = None,
    chooser: IlluminationChooser | None = None,
    clock: StageClock | None = None,
) -> FrameFeatures:
    """Describe (H, W) uint8 ``image``; ``image=None`` with ``error`` makes an unreadable frame.
    Pass a reused ``detector`` (``pairvo.features.detect.make_detector``) to save its construction, and
    the sequence's ``chooser`` so ``normalise: auto`` judges the frame with the ones before it.
    ``clock`` times the work as stage ``detect`` (normalisation included)."""
    if image is None:
        return FrameFeatures(
            index,
            timestamp,
            Keypoints.empty(conf.detect.detector.binary),
            pose=pose,
            speed=speed,
            object_ids=object_ids,
            error=error or "no image",
        )
    with timed(clock, "detect"):
        norm, method, stats = normalise_illumination(image, conf.detect, chooser)
        kp = detect_and_describe(norm, conf.detect, detector)
    return FrameFeatures(
        index, timestamp, kp, blur_score(image), pose, speed, object_ids, normalise=method, stats=stats, image=image
    )


@dataclass
class PairResult:
    """One pair. ``matches``: column name → (M,) array, the MATCHES schema's columns (None for a
    column with no values: ``is_static`` off synthetic sources); ``row``: the PAIRS schema's
    columns; ``R`` (3, 3), ``t`` (3,) unit: the estimated ``T_t⁻¹ T_{t+1}`` (None unless the
    status is OK; PURE_ROTATION has R only). ``evidence``: the pair's own two-view evidence, the
    next pair's motion prior (:class:`~pairvo.features.psc_ransac.MotionPrior`; None without a model)."""

    status: PairStatus
    matches: dict[str, np.ndarray | None]
    row: dict[str, Any]
    R: np.ndarray | None = None
    t: np.ndarray | None = None
    evidence: MotionPrior | None = None


def flag_frame_size_mismatch(result: PairResult) -> PairResult:
    """The pair of a frame whose size differs from the sequence's first frame (read as unusable by
    :meth:`~pairvo.pipelines.readers.SequenceReader.read_sized_image`): status ``frame_size_mismatch``,
    no motion. One function for the batch job and the streaming session, so both flag it alike."""
    result.row["status"] = PairStatus.FRAME_SIZE_MISMATCH.value
    return PairResult(PairStatus.FRAME_SIZE_MISMATCH, result.matches, result.row)


def pair_seed(conf: FeatureConfig, pair_index: int) -> int:
    return (conf.seed * 1_000_003 + int(pair_index)) % (2**31 - 1)


def _static_at(ids: np.ndarray | None, uv: np.ndarray) -> np.ndarray | None:
    if ids is None:
        return None
    h, w = ids.shape[:2]
    c = np.clip(np.rint(uv[:, 0]).astype(np.int64), 0, w - 1)
    r = np.clip(np.rint(uv[:, 1]).astype(np.int64), 0, h - 1)
    return ids[r, c] == 0


def _empty_matches() -> dict[str, np.ndarray | None]:
    return {f.name: np.zeros(0, f.type.to_pandas_dtype()) for f in MATCHES}


#: the pairs-table columns of one frame of the pair (suffix "0": the first frame, "1": the second),
#: written from its :class:`FrameFeatures` (:meth:`FrameFeatures.illumination_columns` for the last five)
FRAME_COLUMNS = ("n_kp", "brightness", "blur", "norm", "norm_clip", "norm_sigma", "noise", "range")
#: the pairs-table columns the source gives whatever its images: indices, times, calibration, truth
SOURCE_COLUMNS = (
    *("pair", "frame0", "frame1", "t0", "t1", "split", "fx", "camera_height", "speed"),
    *("gt_tx", "gt_ty", "gt_tz", "gt_rx", "gt_ry", "gt_rz"),
)
#: the counts of a pair's matches and inliers: 0 until matching runs
COUNT_COLUMNS = ("n_matches", "n_ransac_inliers", "n_psc_inliers", "n_clusters", "n_rejected_clusters")


def unreadable_row(row: Mapping[str, Any], sides: tuple[str, ...]) -> dict[str, Any]:
    """The pairs-table row :func:`match_pair` writes when the frames on ``sides`` ("0": the first,
    "1": the second) could not be used, from ``row``, the same pair's row with both frames read:
    status ``unreadable_frame``, the source's columns and the used frame's own, no keypoints on an
    unused frame, zero counts, everything else null. Columns outside the pairs schema (a dataset's
    partition columns) are kept. What training reads for a dropped frame (``unreadable_frames``
    in :class:`pairvo.models.train_config.TrainConfig`)."""
    out: dict[str, Any] = {**row, **{f.name: None for f in PAIRS}}
    out.update({c: row[c] for c in SOURCE_COLUMNS}, status=PairStatus.UNREADABLE_FRAME.value)
    out.update(dict.fromkeys(COUNT_COLUMNS, 0))
    for side in ("0", "1"):
        if side in sides:
            out.update({f"n_kp{side}": 0, f"brightness{side}": float("nan"), f"blur{side}": float("nan")})
        else:
            out.update({f"{c}{side}": row[f"{c}{side}"] for c in FRAME_COLUMNS})
    return out


def _pair_row(
    prev: FrameFeatures,
    cur: FrameFeatures,
    K: np.ndarray,
    conf: FeatureConfig,
    split: str | None,
    camera_height_m: float | None,
) -> dict[str, Any]:
    """The pairs-table row of ``prev`` → ``cur`` before matching: the frames' own columns and the
    ground truth (relative pose, speed) where the source has it; the rest None."""
    row: dict[str, Any] = {f.name: None for f in PAIRS}
    row.update(fx=float(K[0, 0]), camera_height=camera_height_m)
    row.update(
        pair=prev.index,
        frame0=prev.index,
        frame1=cur.index,
        t0=prev.timestamp,
        t1=cur.timestamp,
        split=split,
        n_kp0=len(prev.kp),
        n_kp1=len(cur.kp),
        **dict.fromkeys(COUNT_COLUMNS, 0),
        brightness0=prev.brightness,
        brightness1=cur.brightness,
        blur0=prev.blur,
        blur1=cur.blur,
        **prev.illumination_columns("0", conf.detect),
        **cur.illumination_columns("1", conf.detect),
    )
    dt = cur.timestamp - prev.timestamp
    if prev.pose is not None and cur.pose is not None:
        gt = pose_to_6dof(invert_pose(prev.pose) @ cur.pose)
        row.update(zip(("gt_tx", "gt_ty", "gt_tz", "gt_rx", "gt_ry", "gt_rz"), map(float, gt)))
        if dt > 0:
            row["speed"] = float(np.linalg.norm(gt[:3]) / dt)
    elif prev.speed is not None and cur.speed is not None:
        row["speed"] = 0.5 * (prev.speed + cur.speed)

    return row


def _add_road_plane(
    row: dict[str, Any],
    cols: dict[str, Any],
    x0: np.ndarray,
    x1: np.ndarray,
    res: PscResult,
    K: np.ndarray,
    conf: FeatureConfig,
    seed: int,
) -> None:
    """Fit the road plane to the pose's PSC inliers (``x0``, ``x1`` (N, 3) homogeneous normalised)
    and write its columns into ``row`` and its inliers into ``cols["road_inlier"]``."""
    assert res.fit is not None  # called for a pair with a pose
    keep = np.nonzero(res.psc_inlier)[0]
    plane = fit_road_plane(x0[keep, :2], x1[keep, :2], res.fit.R, res.fit.t, float(K[0, 0]), conf.road, seed)
    if plane is not None:
        assert plane.A is not None and plane.b is not None  # fit_road_plane always gives the moments
        cols["road_inlier"][keep[plane.inliers]] = True
        row.update(zip(("road_nx", "road_ny", "road_nz"), map(float, plane.normal)))
        row.update(
            road_inv_d=plane.inv_d,
            road_n_inliers=int(plane.inliers.sum()),
            road_n_candidates=plane.n_candidates,
            road_spread=plane.spread,
            **moments_to_columns(plane.A, plane.b),
        )


def _add_photometric_road(
    row: dict[str, Any], prev: FrameFeatures, cur: FrameFeatures, res: PscResult, K, conf, body_rows=None
) -> None:
    """Sweep the road patch between the pair's frames (``pairvo.features.road_photometric``) with the road
    normal under the camera: the sparse plane's normal (else the camera's down axis) made
    perpendicular to the pair's E direction (``motion_normals``), searching around the sparse step;
    ``body_rows``: the camera's own vehicle in view (:meth:`pairvo.features.body_mask.BodyMask.first_rows`)."""
    assert res.fit is not None
    if not conf.road.photo or prev.image is None or cur.image is None or prev.image.shape != cur.image.shape:
        return
    fitted = np.array([np.nan if row.get(k) is None else row[k] for k in ("road_nx", "road_ny", "road_nz")], float)
    if not np.isfinite(fitted).all():
        fitted = np.array([0.0, 1.0, 0.0])
    normal = motion_normals(fitted, -res.fit.R.T @ res.fit.t)  # the camera's motion in camera-0 axes
    if not np.isfinite(normal).all():
        return
    road = photometric_road(
        prev.image, cur.image, K, res.fit.R, res.fit.t, normal, row.get("road_inv_d"), conf.road, body_rows
    )
    if road is not None:
        row.update(road.columns())


def _off_body(u0: np.ndarray, u1: np.ndarray, body_rows: np.ndarray | None) -> np.ndarray | None:
    """(N,) bool: the matches u0 → u1 (N, 2) with neither end on the camera's own vehicle
    (``body_rows`` (W,): its first row per pixel column); None where no body is in view."""
    if body_rows is None:
        return None
    rows = np.asarray(body_rows, np.float64)

    def above(u: np.ndarray) -> np.ndarray:
        c = np.clip(np.rint(u[:, 0]).astype(np.int64), 0, len(rows) - 1)
        return u[:, 1] < rows[c]

    return above(u0) & above(u1)


def match_pair(
    prev: FrameFeatures,
    cur: FrameFeatures,
    K: np.ndarray,
    conf: FeatureConfig,
    split: str | None = None,
    camera_height_m: float | None = None,
    clock: StageClock | None = None,
    prior: MotionPrior | None = None,
    body_rows: np.ndarray | None = None,
) -> PairResult:
    """Match ``prev`` → ``cur``, run PSC-RANSAC and fit the road plane; never raises on degenerate input.
    ``prior``: the previous pair's ``evidence`` (its motion prior; None for a first pair), ``body_rows``
    the camera's own vehicle, kept out of the road sweep and the pose refinement (:func:`body_rows_after`).

    Deterministic: OpenCV's RNG (FLANN trees and RANSAC) is seeded from the pair index
    (``prev.index``). ``K`` (3, 3) is the camera matrix of both frames; ``camera_height_m`` (m) the
    source's true height above the road when it knows it (rendered sequences), stored as truth.
    ``clock`` times the stages ``match`` (FLANN) and ``psc_ransac`` (outlier rejection and E)."""
    K = np.asarray(K, np.float64)
    row = _pair_row(prev, cur, K, conf, split, camera_height_m)
    if not (prev.readable and cur.readable):
        row["status"] = PairStatus.UNREADABLE_FRAME.value
        return PairResult(PairStatus.UNREADABLE_FRAME, _empty_matches(), row)
    seed = pair_seed(conf, prev.index)
    cv2.setRNGSeed(seed)  # FLANN's randomized trees draw from OpenCV's RNG
    with timed(clock, "match"):
        m = match_descriptors(prev.kp.desc, cur.kp.desc, conf.detect.detector.binary, conf.match)
    u0 = prev.kp.pt[m.idx0].astype(np.float64)
    u1 = cur.kp.pt[m.idx1].astype(np.float64)
    with timed(clock, "psc_ransac"):
        res = psc_ransac(u0, u1, K, conf.psc, seed, prior, _off_body(u0, u1, body_rows))
    Ki = np.linalg.inv(K)
    x0 = np.c_[u0, np.ones(len(u0))] @ Ki.T
    x1 = np.c_[u1, np.ones(len(u1))] @ Ki.T
    s0, s1 = _static_at(prev.object_ids, u0), _static_at(cur.object_ids, u1)
    n = len(m)
    cols = {
        "pair": np.full(n, prev.index, np.int32),
        "rank": np.arange(n, dtype=np.int32),
        "u0": u0[:, 0],
        "v0": u0[:, 1],
        "u1": u1[:, 0],
        "v1": u1[:, 1],
        "x0": x0[:, 0],
        "y0": x0[:, 1],
        "x1": x1[:, 0],
        "y1": x1[:, 1],
        "distance": m.distance,
        "ratio": m.ratio,
        "size0": prev.kp.size[m.idx0],
        "angle0": prev.kp.angle[m.idx0],
        "response0": prev.kp.response[m.idx0],
        "octave0": prev.kp.octave[m.idx0],
        "size1": cur.kp.size[m.idx1],
        "angle1": cur.kp.angle[m.idx1],
        "response1": cur.kp.response[m.idx1],
        "octave1": cur.kp.octave[m.idx1],
        "rot_cluster": res.rot_cluster,
        "cluster": res.cluster,
        "ransac_inlier": res.ransac_inlier,
        "psc_inlier": res.psc_inlier,
        "sampson": res.sampson,
        "is_static": None if s0 is None or s1 is None else (s0 & s1),
        "road_inlier": np.zeros(n, bool),
    }
    row.update(
        status=res.status.value,
        n_matches=n,
        n_ransac_inliers=int(res.ransac_inlier.sum()),
        n_psc_inliers=int(res.psc_inlier.sum()),
        n_clusters=res.n_clusters,
        n_rejected_clusters=res.n_rejected_clusters,
        median_flow=float(median(np.linalg.norm(u1 - u0, axis=1))) if n else None,
        model=None if res.model is None else res.model.value,
        model_reason=None if res.model_reason is None else res.model_reason.value,
        model_score=res.model_score,
        dir_prior=None if res.fit is None else res.fit.dir_prior,
        prior_model=None if prior is None else prior.model.value,
    )
    if res.fit is not None:
        _add_road_plane(row, cols, x0, x1, res, K, conf, seed)
        with timed(clock, "road"):
            _add_photometric_road(row, prev, cur, res, K, conf, body_rows)
    matches = {
        f.name: (
            None if cols[f.name] is None else np.asarray(cols[f.name]).astype(f.type.to_pandas_dtype(), copy=False)
        )
        for f in MATCHES
    }
    R_rel, t_rel = _relative_motion(res, row)
    return PairResult(res.status, matches, row, R_rel, t_rel, res.evidence)


def _relative_motion(res: PscResult, row: dict[str, Any]) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The pair's estimated ``T_t⁻¹ T_{t+1}``: R (3, 3) and unit t (3,) (None where it has none),
    written into ``row``'s ``e_r*`` / ``e_t*``."""
    R_rel = t_rel = None
    if res.fit is not None:
        # recoverPose gives X1 = R X0 + t; the pair's motion T_t⁻¹ T_{t+1} is its inverse
        R_rel = res.fit.R.T
        t_rel = -R_rel @ res.fit.t
        t_rel = t_rel / max(np.linalg.norm(t_rel), 1e-12)
        row.update(zip(("e_tx", "e_ty", "e_tz"), map(float, t_rel)))
    elif res.rotation is not None:
        R_rel = res.rotation.T
    if R_rel is not None:
        row.update(zip(("e_rx", "e_ry", "e_rz"), map(float, matrix_to_rotvec(R_rel))))
    return R_rel, t_rel


def warm_chooser(conf: FeatureConfig, images_before: list[np.ndarray | None]) -> IlluminationChooser:
    """An :class:`IlluminationChooser` in the state a stream would have reached after
    ``images_before`` (the frames before a batch chunk's first, oldest first; None = unreadable,
    which a stream skips too): what makes a chunked batch job choose as streaming does."""
    chooser = IlluminationChooser(conf.detect)
    for image in images_before:
        if image is not None:
            chooser.push(frame_stats(image, conf.detect.auto_dark_level))
    return chooser


def body_mask_on(conf: FeatureConfig) -> bool:
    """Whether ``conf`` sweeps the road with the camera's own vehicle kept out (``road.photo_body``)."""
    return conf.road.enabled and conf.road.photo and conf.road.photo_body


def body_rows_after(body: BodyMask, prev: FrameFeatures, cur: FrameFeatures, conf: FeatureConfig) -> np.ndarray | None:
    """Add the pair's frames to ``body`` → the body's rows for its road sweep (None: no body, or
    the sweep or its body mask off in ``conf``)."""
    if not body_mask_on(conf):
        return None
    body.push(prev.image, cur.image)
    return body.first_rows()


class PairStream:
    """Frame-by-frame use (streaming inference): ``push`` each frame, get the pair it closes.

    >>> stream = PairStream(K, FeatureConfig())                     # doctest: +SKIP
    >>> for i, img in enumerate(frames): result = stream.push(img, i, i / 10)
    """

    def __init__(self, K: np.ndarray, conf: FeatureConfig, clock: StageClock | None = None):
        self.K, self.conf = np.asarray(K, np.float64), conf
        self.clock = clock  # times detect, match and psc_ransac of every push
        self.detector = make_detector(conf.detect)
        self.chooser = IlluminationChooser(conf.detect)
        self.prev: FrameFeatures | None = None
        self.prior: MotionPrior | None = None  # the last pair's evidence: the next pair's motion prior
        self.body = BodyMask(float(self.K[0, 0]))  # the camera's own vehicle in view (image-only, causal)
        self.body_pairs: list[int] = []  # the pairs whose road sweep kept that vehicle out
        self.body_share = 0.0  # the most of the frame's height it has covered, in any column

    def push(self, image: np.ndarray | None, index: int, timestamp: float, **frame_kwargs) -> PairResult | None:
        """Describe ``image`` (None = unreadable) and match it to the previous frame (None first)."""
        cur = describe_frame(
            image,
            self.conf,
            index,
            timestamp,
            detector=self.detector,
            chooser=self.chooser,
            clock=self.clock,
            **frame_kwargs,
        )
        out = None
        if self.prev is not None:
            body_rows = body_rows_after(self.body, self.prev, cur, self.conf)
            if body_rows is not None and self.body.shape is not None:
                self.body_pairs.append(self.prev.index)
                self.body_share = max(self.body_share, 1.0 - float(body_rows.min()) / self.body.shape[0])
            out = match_pair(self.prev, cur, self.K, self.conf, clock=self.clock, prior=self.prior, body_rows=body_rows)
            self.prior = out.evidence
        self.prev = cur
        return out
