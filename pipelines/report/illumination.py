"""Illumination normalisations compared on one sequence with ground truth (issue 13).

:func:`compare_normalisations` streams a sequence's frames through the real feature stage
(:class:`pairvo.features.pair.PairStream`, what ``vo-infer`` runs) once per normalisation method
(``pairvo.features.detect.Normalise``: ``none`` = raw frames, ``auto``, ``clahe``, ...), everything
else as the given :class:`~pairvo.features.pair.FeatureConfig`, and scores each pair's essential-matrix
motion against the reader's ground-truth poses. The scenario report tabulates it for its real
and derived test sets; ``benchmarks/bench_illumination.py`` is the fuller study (more methods,
rendered sets, match truth, a parameter sweep).
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Sequence

import numpy as np

from pairvo.core.errors import InputError
from pairvo.core.evaluation import evaluate_poses
from pairvo.core.geometry import compose_relative, invert_pose, make_pose, path_lengths, rotation_angle
from pairvo.core.metrics import Alignment
from pairvo.features.detect import FrameStats, IlluminationChooser, Normalise, frame_stats
from pairvo.features.pair import FeatureConfig, PairResult, PairStream
from pairvo.features.schema import PairStatus
from pairvo.pipelines.readers import SequenceReader

#: the methods compared when the caller names none: raw frames and the presets' default
DEFAULT_METHODS: tuple[str, ...] = ("none", "auto")
#: the direction a pair without an E pose is given (camera axes: +z is straight ahead)
FORWARD = np.array([0.0, 0.0, 1.0])


def with_normalisation(conf: FeatureConfig, method: Normalise | str) -> FeatureConfig:
    """``conf`` with ``detect.normalise`` replaced by ``method`` (everything else unchanged)."""
    return dataclasses.replace(conf, detect=dataclasses.replace(conf.detect, normalise=Normalise(method)))


def pose_errors(R: np.ndarray | None, t: np.ndarray | None, T: np.ndarray) -> tuple[float | None, float | None]:
    """Rotation error and translation-direction error in degrees of an estimated pair motion —
    ``R`` (3, 3) and unit ``t`` (3,) (either None where the pair has none) — against the true
    relative pose ``T`` (4, 4) = ``T_t⁻¹ T_{t+1}``. The direction error is None where the true
    step is (near) zero."""
    rot = tdir = None
    if R is not None:
        rot = float(np.degrees(rotation_angle(R.T @ T[:3, :3])))
    g = T[:3, 3]
    if t is not None and np.linalg.norm(g) > 1e-9 and np.linalg.norm(t) > 0:
        cos = float(t @ g / (np.linalg.norm(g) * np.linalg.norm(t)))
        tdir = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return rot, tdir


def median_of(values: Sequence[float | None]) -> float | None:
    """Median of the finite values (None and NaN left out); None when there are none."""
    v = [x for x in values if x is not None and np.isfinite(x)]
    return float(np.median(v)) if v else None


def stream_results(
    images: Sequence[np.ndarray | None],
    errors: Sequence[str | None],
    timestamps: np.ndarray,
    K: np.ndarray,
    conf: FeatureConfig,
) -> tuple[list[PairResult], list[str | None]]:
    """``images`` (N of (H, W) uint8, None = unreadable with its ``errors`` entry) streamed through
    a fresh :class:`PairStream` under ``conf``: the (N−1) pair results and the (N) normalisation
    each frame got (None where unreadable)."""
    stream = PairStream(K, conf)
    results: list[PairResult] = []
    applied: list[str | None] = []
    for i, img in enumerate(images):
        r = stream.push(img, i, float(timestamps[i]), error=errors[i])
        prev = stream.prev
        assert prev is not None  # push() keeps the frame it was given as the stream's previous one
        applied.append(None if prev.normalise is None else prev.normalise.value)
        if r is not None:
            results.append(r)
    return results, applied


def score_results(
    results: Sequence[PairResult], applied: Sequence[str | None], poses: np.ndarray, timestamps: np.ndarray
) -> dict:
    """The numbers of one method on one sequence, from its pair ``results`` (P), the frames'
    ``applied`` normalisations (N = P + 1), the true camera-to-world ``poses`` (N, 4, 4) and the
    ``timestamps`` (N,).

    ``drift_true_step_pct``: every pair's E rotation and unit direction scaled to the true step
    length (‖translation of T_t⁻¹ T_{t+1}‖), composed from the first true pose and scored
    unaligned (:func:`pairvo.core.evaluation.evaluate_poses`, ``Alignment.NONE``: final position error
    in % of the true path length); a pair without an E pose (status ≠ ok) gets zero rotation and
    the forward direction (+z), as a plain geometric VO with no history would."""
    true_rel = invert_pose(poses[:-1]) @ poses[1:]  # (P, 4, 4)
    steps = np.linalg.norm(true_rel[:, :3, 3], axis=1)  # (P,) metres
    rot_err, dir_err, est_rel = [], [], np.empty_like(true_rel)
    n_without_e = 0
    for k, r in enumerate(results):
        e_rot, e_dir = pose_errors(r.R, r.t, true_rel[k])
        rot_err.append(e_rot)
        dir_err.append(e_dir)
        if r.status is PairStatus.OK and r.R is not None and r.t is not None:
            R, t = r.R, r.t
        else:
            R, t = np.eye(3), FORWARD
            n_without_e += 1
        est_rel[k] = make_pose(R, t * steps[k])
    est = compose_relative(est_rel, first=poses[0])
    drift = evaluate_poses(poses, est, Alignment.NONE, timestamps).drift_pct
    frames = list(applied)
    counts: dict[str, int] = {}
    for a in frames:
        key = a if a is not None else "unreadable"
        counts[key] = counts.get(key, 0) + 1
    normalised = sum(v for k, v in counts.items() if k not in ("none", "unreadable"))
    rows = [r.row for r in results]
    return {
        "pairs": len(results),
        "median_n_matches": median_of([row["n_matches"] for row in rows]),
        "median_n_ransac_inliers": median_of([row["n_ransac_inliers"] for row in rows]),
        "median_n_psc_inliers": median_of([row["n_psc_inliers"] for row in rows]),
        "pairs_not_ok": int(sum(r.status is not PairStatus.OK for r in results)),
        "pairs_without_e": int(n_without_e),
        "median_rot_err_deg": median_of(rot_err),
        "median_tdir_err_deg": median_of(dir_err),
        "frames": len(frames),
        "frames_by_normalisation": {k: counts[k] for k in sorted(counts)},
        "share_frames_normalised": normalised / len(frames) if frames else 0.0,
        "drift_true_step_pct": drift,
    }


def planned_normalisations(stats: Sequence[FrameStats | None], conf: FeatureConfig) -> list[str | None]:
    """The normalisation a stream under ``conf`` gives each frame, from the frames' raw
    statistics (``pairvo.features.detect.frame_stats``; None = unreadable, which a stream skips), as
    :func:`pairvo.features.detect.normalise_illumination` chooses it with the stream's chooser: (N,)."""
    chooser = IlluminationChooser(conf.detect)
    return [None if s is None else chooser.choose(s).value for s in stats]


def compare_normalisations(
    reader: SequenceReader, conf: FeatureConfig, methods: Sequence[Normalise | str] = DEFAULT_METHODS
) -> dict:
    """Each of ``methods`` on every frame of ``reader`` (a sequence with ground-truth poses, N ≥ 2
    frames), the feature stage otherwise as ``conf``.

    The frames are decoded once and streamed through a fresh :class:`PairStream` per method (an
    ``auto`` chooser starts from scratch, as a stream does). A method that gives every frame the
    same normalisation as a method already streamed (``auto`` on well-lit frames is ``none``) has
    the very same pairs, so its numbers are that method's, not recomputed (``reused`` says which).
    Returns::

        {"sequence": name, "frames": N, "pairs": N - 1, "path_length_m": float,
         "methods": {method: score_results(...)},   # in the order given, duplicates dropped
         "reused": {method: the method whose stream it shares},
         "seconds": {method: wall time of its stream + scoring},
         "stream_seconds": {method: the feature stage alone, decoding excluded (a reused method: its source's)}}

    ``score_results`` per method: median matches, E (RANSAC) and PSC inliers per pair, pairs not
    OK, median rotation and translation-direction error (degrees) of each pair's E motion
    (``PairResult.R``, ``PairResult.t``) against ``T_t⁻¹ T_{t+1}`` of ``reader.poses`` (N, 4, 4),
    the frames by the normalisation they got and the share normalised (not ``none``), and the
    drift with the true step length. InputError when the sequence has no complete ground truth.
    """
    poses = reader.poses
    n = len(reader)
    if poses is None or len(poses) != n or not np.isfinite(poses).all():
        raise InputError(reader.root, "comparing normalisations needs a ground-truth pose for every frame")
    if n < 2:
        raise InputError(reader.root, f"comparing normalisations needs at least 2 frames, got {n}")
    poses = np.asarray(poses, np.float64)
    timestamps = np.asarray(reader.timestamps, np.float64)
    images, errors = [], []
    for i in range(n):
        img, why, _ = reader.try_read_image(i)
        images.append(img)
        errors.append(why)
    stats = [None if img is None else frame_stats(img, conf.detect.auto_dark_level) for img in images]
    K = reader.intrinsics.K
    out: dict = {
        "sequence": reader.name,
        "frames": n,
        "pairs": n - 1,
        "path_length_m": float(path_lengths(poses)[-1]),
        "methods": {},
        "reused": {},
        "seconds": {},
        "stream_seconds": {},
    }
    streamed: dict[tuple, str] = {}  # the frames' planned normalisations → the method streamed with them
    for method in dict.fromkeys(Normalise(m).value for m in methods):
        t0 = time.perf_counter()
        mconf = with_normalisation(conf, method)
        plan = tuple(planned_normalisations(stats, mconf))
        if plan in streamed:
            out["reused"][method] = streamed[plan]
            out["methods"][method] = copy.deepcopy(out["methods"][streamed[plan]])
            out["stream_seconds"][method] = out["stream_seconds"][streamed[plan]]
        else:
            t_stream = time.perf_counter()
            results, applied = stream_results(images, errors, timestamps, K, mconf)
            out["stream_seconds"][method] = time.perf_counter() - t_stream
            if tuple(applied) != plan:  # the plan mirrors the stream's chooser; a mismatch is a bug
                raise RuntimeError(f"{method}: the stream normalised {applied}, planned {list(plan)}")
            streamed[plan] = method
            out["methods"][method] = score_results(results, applied, poses, timestamps)
        out["seconds"][method] = time.perf_counter() - t0
    return out
