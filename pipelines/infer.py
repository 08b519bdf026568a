"""``vo-infer``: streaming monocular VO — frames in, one pose per frame appended as it goes.

For each new frame: decode → detect + describe → FLANN match against the previous frame →
PSC-RANSAC (all :class:`features.pair.PairStream`, the code ``extract-features`` runs) → the
pair's model inputs (:func:`models.data.pair_tensors`, the streaming twin of the Parquet loader)
→ one LSTM step with the carried state (``MotionNet.step`` on torch, or the exported graph on
onnxruntime) → ``pose_{t+1} = pose_t · pose_from_6dof(motion_t)`` → one line appended to the
output and flushed. The trajectory is therefore the one ``evaluate`` computes offline from the
same frames. The poses stream into ``OUT.partial`` (readable while it grows), renamed to ``OUT``
when the run completes: a run killed at frame 900 leaves 900 complete poses in ``OUT.partial`` and
an earlier complete ``OUT`` untouched.

A frame that cannot be decoded, or a pair whose geometry fails (too few matches or inliers,
degenerate), is reported once and still gets a pose: the model sees the pair's status
columns and carries on from its state, exactly as in training.

Library: :func:`infer` → :class:`InferResult` (poses, per-stage timings, reported frames).
The onnx backend (:mod:`models.onnx_runtime`) needs neither torch nor Lightning.
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import json
import logging
import os
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Callable, Iterator, Protocol, Sequence

import cv2
import numpy as np
from tqdm import tqdm

from features.pair import FeatureConfig, PairStream
from features.psc_ransac import PairStatus

from core.atomic import atomic_write_text
from pipelines.common.cli import run as run_cli
from pipelines.common.cli import setup_logging
from core.errors import ConfigError, InputError
from pipelines.common import guards
from pipelines.common.guards import check_model_file, partial_output, refuse_output_among_inputs
from core.geometry import pose_from_6dof
from .readers import (ResizedReader, SequenceReader, SourceKind, image_size, intrinsics_from_args, list_images, open_sequence,
                      parse_spec)
from core.trajectory_io import TrajectoryFormat, format_kitti_row, format_tum_row, parse_format

logger = logging.getLogger("pairvo.infer")

#: pair statuses worth a report: the geometry failed and the pose rests on the model's state alone
FAILED = (PairStatus.TOO_FEW_MATCHES, PairStatus.TOO_FEW_INLIERS, PairStatus.DEGENERATE)
#: what happens to the pose over a flagged pair (README "What pairvo does with bad input")
FLAGGED_NOTE = "the pose moves by the model's motion for a flagged pair (the end-of-run summary says how far)"
#: the stages timed per frame, in pipeline order
STAGES = ("decode", "detect", "match", "psc_ransac", "pair_other", "tensors", "lstm", "output")


class Backend(str, Enum):
    TORCH = "torch"
    ONNX = "onnx"


class MotionStepper(Protocol):
    """A motion model stepped one pair at a time, carrying its LSTM state."""

    meta: dict[str, Any]

    def step(self, tokens: np.ndarray, mask: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        """(N, Ft) float32, (N,) bool, (Fp,) float32 → (6,) float64 motion; advances the state."""


class TorchStepper:
    """``MotionNet.step`` of a run folder / ``model.pt`` (imports torch)."""

    def __init__(self, path: str | os.PathLike, threads: int | None = 1):
        import torch

        from models.train import load_model

        if threads is not None:
            torch.set_num_threads(int(threads))
        self._torch = torch
        source = check_model_file(path)   # "not a pairvo model: …" for garbage, empty or foreign files
        try:
            self.net, self.meta = load_model(source)
        except Exception as exc:  # noqa: BLE001  (torch raises many kinds for a damaged or foreign checkpoint)
            raise InputError(source, f"not a pairvo model: its weights do not load ({type(exc).__name__}: {exc})") \
                from None
        self.state = None

    def step(self, tokens: np.ndarray, mask: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        t = self._torch
        motion, self.state = self.net.step(t.from_numpy(tokens), t.from_numpy(mask), t.from_numpy(pairs), self.state)
        return motion.double().numpy()   # the same cast as models.train.predict_sequence


class OnnxStepper:
    """The exported graph on onnxruntime (no torch)."""

    def __init__(self, path: str | os.PathLike, threads: int | None = 1):
        from models.onnx_runtime import OnnxMotionModel

        self.model = OnnxMotionModel(path, threads)
        self.meta = self.model.meta
        self.state = None

    def step(self, tokens: np.ndarray, mask: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        motion, self.state = self.model.step(tokens, mask, pairs, self.state)
        return motion.astype(np.float64)


def load_stepper(model: str | os.PathLike, backend: Backend | str | None = None,
                 threads: int | None = 1) -> MotionStepper:
    """``model``: a run folder, a ``model.pt`` or an exported ``.onnx``; ``backend`` defaults to
    onnx for ``.onnx`` files and torch otherwise."""
    path = Path(model)
    is_onnx = path.suffix.lower() == ".onnx"
    backend = Backend(backend) if backend is not None else (Backend.ONNX if is_onnx else Backend.TORCH)
    if not path.exists():
        raise InputError(path, "model does not exist: expected a train-lstm run folder, a model.pt or a .onnx file")
    if backend is Backend.ONNX and not is_onnx:
        raise ConfigError(f"--backend onnx needs an exported model: run `export-model {path} --out model.onnx` "
                          "and pass --model model.onnx")
    if backend is Backend.TORCH and is_onnx:
        raise ConfigError(f"{path} is an ONNX export: use --backend onnx, or pass the run folder for --backend torch")
    if backend is Backend.TORCH and path.is_dir() and not (path / "model.pt").is_file():
        raise InputError(path, "not a run folder (no model.pt); run train-lstm first")
    return OnnxStepper(path, threads) if backend is Backend.ONNX else TorchStepper(path, threads)


def resolve_feature_config(meta: dict[str, Any], preset: str | os.PathLike | None = None) -> FeatureConfig:
    """The extraction preset the model was trained on, from its metadata or checked against it.

    Order: ``preset`` when given (refused unless it is the model's); else the stored
    ``feature_config``; else the preset of ``configs/extract/`` whose fingerprint is the
    model's ``features_fingerprint``. ConfigError when none fits.
    """
    from .extract_features import PRESET_DIR, load_preset

    stored = meta.get("feature_config")
    stored_conf = FeatureConfig.from_dict(stored, "model metadata feature_config") if stored else None
    wanted = meta.get("features_fingerprint")
    if preset is not None:
        conf, chunk = load_preset(preset)
        if stored_conf is not None:
            if conf.fingerprint() != stored_conf.fingerprint():
                raise ConfigError(f"preset {conf.name!r} is not the one the model was trained on "
                                  f"({stored_conf.name!r}): drop --preset or pass --preset {stored_conf.name}")
        elif wanted is not None and conf.fingerprint(chunk_frames=chunk) != wanted:
            raise ConfigError(f"preset {conf.name!r} (fingerprint {conf.fingerprint(chunk_frames=chunk)}) is not "
                              f"the one the model was trained on (features fingerprint {wanted})")
        return conf
    if stored_conf is not None:
        return stored_conf
    for path in sorted(PRESET_DIR.glob("*.yaml")):
        conf, chunk = load_preset(path)
        if wanted is not None and conf.fingerprint(chunk_frames=chunk) == wanted:
            logger.info("features fingerprint %s is preset %r", wanted, conf.name)
            return conf
    raise ConfigError(f"the model's metadata does not say which extraction preset it was trained on "
                      f"(features fingerprint {wanted}, no preset of {PRESET_DIR} matches): pass --preset NAME|FILE")


# ---------------------------------------------------------------------------------------------- input


def _find_times(folder: Path, n_images: int) -> Path | None:
    """``times.txt`` beside the images or one level up (KITTI's ``NN/image_0`` + ``NN/times.txt``)
    with one stamp per image, else None."""
    from core.trajectory_io import read_timestamps

    for candidate in (folder / "times.txt", folder.parent / "times.txt"):
        if candidate.is_file():
            try:
                if len(read_timestamps(candidate)) == n_images:
                    return candidate
            except InputError:
                pass
            logger.warning("ignoring %s: not one timestamp per image", candidate)
    return None


def _video_size(path: Path) -> tuple[int, int] | None:
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            return None
        return int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    finally:
        cap.release()


def open_input(source: str | os.PathLike, calib: str | os.PathLike | None = None, fx: float | None = None,
               fy: float | None = None, cx: float | None = None, cy: float | None = None,
               times: str | os.PathLike | None = None, fps: float | None = None) -> SequenceReader:
    """``video.mp4`` | ``IMAGE_DIR`` | ``kind:PATH`` → a lazy :class:`SequenceReader`.

    A video or an image folder needs intrinsics: ``calib`` (a calibration file) or all of
    ``fx fy cx cy``. Image folders take timestamps from ``times``, else from a ``times.txt``
    beside or above the images (KITTI layout), else ``i / fps`` (10 Hz by default).
    """
    text = str(source)
    kind_text = text.partition(":")[0].lower()
    if ":" in text and kind_text in {k.value for k in SourceKind}:
        kind, path = parse_spec(text)
    else:
        path = Path(text).expanduser()
        if not path.exists():
            raise InputError(path, "input does not exist: expected a video file, an image folder or KIND:PATH")
        kind = SourceKind.FOLDER if path.is_dir() else SourceKind.VIDEO
    has_intrinsics = calib is not None or any(v is not None for v in (fx, fy, cx, cy))
    if kind not in (SourceKind.FOLDER, SourceKind.VIDEO):
        if has_intrinsics or times is not None or fps is not None:
            raise ConfigError(f"{kind.value}: sources bring their own calibration and timestamps; "
                              "drop --calib/--fx/--fy/--cx/--cy/--times/--fps")
        return open_sequence(f"{kind.value}:{path}")
    intrinsics = None
    if has_intrinsics:
        size = image_size(list_images(path)[0]) if kind is SourceKind.FOLDER else _video_size(path)
        if size is None:
            raise InputError(path, "OpenCV cannot open this video")
        intrinsics = intrinsics_from_args(calib, fx, fy, cx, cy, width=size[0], height=size[1])
    if kind is SourceKind.VIDEO:
        if times is not None:
            raise ConfigError("--times is for image folders; a video's timestamps come from its frame rate (--fps)")
        return open_sequence(f"video:{path}", intrinsics=intrinsics, fps=fps, speeds=False)
    if intrinsics is None:
        return open_sequence(f"folder:{path}", intrinsics=None)   # raises the "needs intrinsics" error
    if times is None:
        times = _find_times(path, len(list_images(path)))
        if times is not None:
            logger.info("timestamps from %s", times)
    return open_sequence(f"folder:{path}", intrinsics=intrinsics, times=times, fps=10.0 if fps is None else fps)


# ---------------------------------------------------------------------------------------------- timing


class _Clock:
    """Seconds per stage for the current frame."""

    def __init__(self):
        self.now: dict[str, float] = dict.fromkeys(STAGES, 0.0)

    def add(self, stage: str, seconds: float) -> None:
        self.now[stage] += seconds

    def take(self) -> dict[str, float]:
        out, self.now = self.now, dict.fromkeys(STAGES, 0.0)
        return out


@contextlib.contextmanager
def _timed_feature_stages(clock: _Clock) -> Iterator[None]:
    """Time detect, match and PSC-RANSAC *inside* the one ``PairStream``/``match_pair`` code path
    by wrapping the module-level functions it calls (restored on exit), rather than copying it."""
    import features.pair as fp

    def timed(fn: Callable, stage: str) -> Callable:
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                clock.add(stage, time.perf_counter() - t0)
        return wrapper

    originals = {}
    for name, stage in (("describe_frame", "detect"), ("match_descriptors", "match"), ("psc_ransac", "psc_ransac")):
        fn = getattr(fp, name, None)
        if callable(fn):
            originals[name] = fn
            setattr(fp, name, timed(fn, stage))
    try:
        yield
    finally:
        for name, fn in originals.items():
            setattr(fp, name, fn)


@dataclass
class FrameIssue:
    """A frame reported once: unreadable, or its pair with the previous frame failed."""

    index: int
    kind: str          # "unreadable_frame" or a failed PairStatus value
    message: str


@dataclass
class InferResult:
    """What one run produced. ``poses`` (F, 4, 4) camera-to-world, one per frame (first = identity);
    ``timestamps`` (F,); ``motions`` (F−1, 6) the model's outputs; ``stage_seconds`` stage →
    (F,) seconds per frame; ``seconds``: wall time of the whole loop."""

    out: Path
    fmt: TrajectoryFormat
    backend: Backend
    preset: str
    poses: np.ndarray
    timestamps: np.ndarray
    motions: np.ndarray
    status: dict[str, int]
    issues: list[FrameIssue]
    stage_seconds: dict[str, np.ndarray]
    seconds: float
    frame_size: tuple[int, int] = (0, 0)
    meta: dict[str, Any] = field(default_factory=dict)
    camera_height_m: float = float("nan")
    scale: float = 1.0

    @property
    def record_path(self) -> Path:
        """The run record beside the trajectory: ``<out>.json``."""
        return self.out.with_name(self.out.name + ".json")

    @property
    def n_poses(self) -> int:
        return len(self.poses)

    @property
    def fps(self) -> float:
        return self.n_poses / self.seconds if self.seconds > 0 else float("nan")

    def stage_ms(self) -> dict[str, dict[str, float]]:
        """Per stage: mean and median milliseconds per frame (pairs-only stages over the pairs)."""
        out = {}
        for stage, s in self.stage_seconds.items():
            vals = s[1:] if stage in ("match", "psc_ransac", "pair_other", "tensors", "lstm") and len(s) > 1 else s
            out[stage] = {"mean": float(1e3 * np.mean(vals)) if len(vals) else 0.0,
                          "median": float(1e3 * np.median(vals)) if len(vals) else 0.0}
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"out": str(self.out), "format": self.fmt.value, "backend": self.backend.value, "preset": self.preset,
                "camera_height_m": self.camera_height_m, "scale": self.scale,
                "frames": self.n_poses, "frame_size": list(self.frame_size), "seconds": self.seconds,
                "frames_per_s": self.fps, "stage_ms": self.stage_ms(), "status": self.status,
                "issues": [i.__dict__ for i in self.issues]}


#: how far (relative) the frame width may be from the model's training width without resizing:
#: the model's pixel-valued inputs are divided by the focal length, so a few per cent do not
#: matter, while resampling by such a factor only blurs and re-samples the keypoints
RESIZE_TOLERANCE = 0.05


def resize_factor(width: int, target: int, tol: float = RESIZE_TOLERANCE) -> float:
    """The factor that brings a ``width``-pixel frame to a model trained at ``target`` pixels:
    1 within ``tol``; else an exact 1/k (k = 2, 3, …: a clean box filter) when that lands within
    ``tol`` of ``target``; else ``target / width``."""
    ratio = target / width
    if abs(ratio - 1.0) <= tol:
        return 1.0
    k = round(1.0 / ratio)
    if k >= 2 and abs(width / k / target - 1.0) <= tol:
        return 1.0 / k
    return ratio


def model_resolution(reader: SequenceReader, spec: dict, scale: float | None) -> tuple[SequenceReader, float]:
    """``reader`` resized as the model needs: by ``scale`` when given, else by :func:`resize_factor`
    to the width of the model's training images (``spec['camera']``; models without one:
    unchanged). → (reader, scale)."""
    if scale is None:
        camera = spec.get("camera") or {}
        width = reader.intrinsics.width
        scale = resize_factor(width, int(camera["width"])) if camera.get("width") and width else 1.0
        if abs(scale - 1.0) > 1e-9:
            logger.info("resizing %dx%d frames by %.4f towards the model's training width %d (--scale overrides)",
                        width, reader.intrinsics.height, scale, int(camera["width"]))
    if not (np.isfinite(scale) and scale > 0):
        raise InputError(None, f"scale must be a positive number, got {scale}")
    return (reader if abs(scale - 1.0) <= 1e-9 else ResizedReader(reader, scale)), float(scale)


def write_run_record(res: "InferResult", model) -> Path:
    """``<out>.json`` beside the trajectory: the camera height, scale, model and frame size it was
    made with (a trajectory's metres mean nothing without its height)."""
    record = {"trajectory": res.out.name, "model": str(model) if isinstance(model, (str, os.PathLike)) else None,
              **{k: v for k, v in res.to_dict().items() if k not in ("out", "stage_ms", "issues")}}
    return atomic_write_text(res.record_path, json.dumps(record, indent=2, default=str) + "\n")


def infer(model: str | os.PathLike | MotionStepper, source: str | os.PathLike | SequenceReader,
          out: str | os.PathLike, fmt: TrajectoryFormat | str = TrajectoryFormat.TUM,
          backend: Backend | str | None = None, preset: str | os.PathLike | None = None,
          threads: int | None = 1, progress: bool | None = None, max_frames: int | None = None,
          camera_height: float = 1.65, scale: float | None = None) -> InferResult:
    """Stream ``source`` through the feature stage and the model; write one pose per frame to ``out``.

    ``camera_height``: the camera's height above the road (m; 1.65 is KITTI's car). The model
    works in units of it, so it is the only metric input: twice the height, twice the path.
    ``scale``: resize frames by this factor first; None (default) resizes them to the width of
    the model's training images, as the model expects (1: leave them).

    ``model``: run folder, ``model.pt``, ``.onnx`` or a ready :class:`MotionStepper`;
    ``source``: a reader or what :func:`open_input` takes (``kind:PATH``; a bare video or
    folder needs intrinsics, so open it with :func:`open_input`). ``threads``: OpenCV and model
    threads (1, the default, is what ``extract-features`` uses per worker, so the features
    are the offline ones); None leaves the process settings. ``progress``: a live line on
    stderr (default: when stderr is a terminal). Each pose is appended to ``out.partial`` and
    flushed as soon as it exists; the file becomes ``out`` when the run completes (an error or
    an interruption keeps it, and leaves an existing ``out`` as it was). ``out`` (and the run
    record beside it) must not be one of the inputs.
    """
    from features.road_plane import RoadTracker
    from models.data import check_spec, pair_tensors

    from .extract_features import flag_frame_size_mismatch

    from features.schema import SCHEMA_VERSION

    fmt = parse_format(fmt)
    stepper = load_stepper(model, backend, threads) if isinstance(model, (str, os.PathLike)) else model
    used_backend = Backend.ONNX if isinstance(stepper, OnnxStepper) else Backend.TORCH
    meta = stepper.meta
    spec = meta.get("feature_spec")
    if not spec:
        raise InputError(str(model), "the model has no feature_spec metadata; retrain with train-lstm")
    check_spec(spec, SCHEMA_VERSION, str(model))
    conf = resolve_feature_config(meta, preset)
    n_tokens = int(spec["tokens_per_pair"])
    if not (np.isfinite(camera_height) and camera_height > 0):
        raise InputError(None, f"camera height must be a positive number of metres, got {camera_height}")
    reader = source if isinstance(source, SequenceReader) else open_input(source)
    reader, used_scale = model_resolution(reader, spec, scale)
    if threads is not None:
        cv2.setNumThreads(int(threads))

    n = len(reader) if max_frames is None else min(len(reader), int(max_frames))
    stamps = np.asarray(reader.timestamps[:n], np.float64)
    K = reader.intrinsics.K
    stream = PairStream(K, conf)
    road = RoadTracker()   # the road normal and step, tracked over the stream as offline over a sequence
    clock = _Clock()
    per_frame: list[dict[str, float]] = []
    poses, motions, issues = [], [], []
    status: Counter = Counter()
    pose = np.eye(4)
    out = Path(out)
    inputs = [*reader.input_files(), *guards.model_files(model if isinstance(model, (str, os.PathLike)) else None)]
    refuse_output_among_inputs(out, inputs)
    refuse_output_among_inputs(out.with_name(out.name + ".json"), inputs, "the run record <out>.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    wrong_size: set[int] = set()   # frames of another size than the first: their pairs are flagged
    show = sys.stderr.isatty() if progress is None else progress
    bar = tqdm(total=n, unit="frame", desc="vo-infer", disable=not show, leave=False)
    logger.info("%s: %d frames, %dx%d, preset %r, %s backend → %s (%s)", reader.root, n, reader.intrinsics.width,
                reader.intrinsics.height, conf.name, used_backend.value, out, fmt.value)
    t_start = time.perf_counter()
    try:
        with partial_output(out, "poses") as fh, _timed_feature_stages(clock):   # OUT.partial, renamed when done
            for i in range(n):
                t0 = time.perf_counter()
                image, error, odd_size = reader.try_read_image(i)
                if odd_size:
                    wrong_size.add(i)
                    issues.append(FrameIssue(i, PairStatus.FRAME_SIZE_MISMATCH.value, error))
                    logger.warning("frame %d not used: %s; %s", i, error, FLAGGED_NOTE)
                elif error is not None:
                    issues.append(FrameIssue(i, PairStatus.UNREADABLE_FRAME.value, error))
                    logger.warning("frame %d skipped: %s; its pairs are flagged unreadable_frame, %s", i, error,
                                   FLAGGED_NOTE)
                t1 = time.perf_counter()
                clock.add("decode", t1 - t0)
                result = stream.push(image, i, float(stamps[i]), error=error)
                if result is not None and (i in wrong_size or i - 1 in wrong_size):
                    result = flag_frame_size_mismatch(result)
                t2 = time.perf_counter()
                feature_time = sum(clock.now[s] for s in ("detect", "match", "psc_ransac"))
                clock.add("pair_other", max(t2 - t1 - feature_time, 0.0))
                if result is not None:
                    status[result.status.value] += 1
                    if result.status in FAILED:
                        msg = (f"pair {i - 1}→{i}: {result.status.value} ({result.row['n_matches']} matches, "
                               f"{result.row['n_psc_inliers']} PSC inliers)")
                        issues.append(FrameIssue(i, result.status.value, msg))
                        logger.warning("frame %d: %s; %s", i, msg, FLAGGED_NOTE)
                    tokens, mask, pairs = pair_tensors(result, n_tokens, road)
                    t3 = time.perf_counter()
                    motion = stepper.step(tokens, mask, pairs).copy()
                    motion[:3] *= camera_height    # the model's unit is the camera height
                    t4 = time.perf_counter()
                    clock.add("tensors", t3 - t2)
                    clock.add("lstm", t4 - t3)
                    motions.append(motion)
                    pose = pose @ pose_from_6dof(motion)
                t5 = time.perf_counter()
                line = format_tum_row(float(stamps[i]), pose) if fmt is TrajectoryFormat.TUM else format_kitti_row(pose)
                fh.write(line + "\n")
                fh.flush()   # a crash later leaves every pose so far on disk, each line whole
                poses.append(pose)
                clock.add("output", time.perf_counter() - t5)
                per_frame.append(clock.take())
                bar.update(1)
                if show and i % 10 == 0:
                    bar.set_postfix(fps=f"{(i + 1) / (time.perf_counter() - t_start):.1f}")
    finally:
        bar.close()
        close = getattr(reader, "close", None)
        if callable(close):
            close()
    seconds = time.perf_counter() - t_start
    stage_seconds = {s: np.array([f[s] for f in per_frame]) for s in STAGES}
    res = InferResult(out, fmt, used_backend, conf.name, np.array(poses).reshape(-1, 4, 4), stamps[:len(poses)],
                      np.array(motions).reshape(-1, 6), dict(sorted(status.items())), issues, stage_seconds, seconds,
                      (reader.intrinsics.width, reader.intrinsics.height), meta,
                      float(camera_height), used_scale)
    write_run_record(res, model)
    logger.info("%d poses in %.2f s: %.1f frames/s; %d frame(s) reported", res.n_poses, seconds, res.fps, len(issues))
    return res


# ---------------------------------------------------------------------------------------------- CLI


def format_report(res: InferResult) -> str:
    """The end-of-run summary: frames/s and the per-stage latency table."""
    ms = res.stage_ms()
    lines = [f"{res.n_poses} poses → {res.out} ({res.fmt.value}); {res.fps:.1f} frames/s end to end "
             f"({res.backend.value} backend, preset {res.preset}, {res.frame_size[0]}x{res.frame_size[1]})",
             f"{'stage':<12} {'mean ms':>8} {'median ms':>10}"]
    names = {"psc_ransac": "PSC-RANSAC", "lstm": "LSTM", "pair_other": "pair cols", "output": "pose+write"}
    for stage in STAGES:
        lines.append(f"{names.get(stage, stage):<12} {ms[stage]['mean']:>8.2f} {ms[stage]['median']:>10.2f}")
    total = sum(v["mean"] for v in ms.values())
    lines.append(f"{'total':<12} {total:>8.2f}")
    if res.issues:
        lines.append(f"{len(res.issues)} frame(s) reported: " + ", ".join(f"{i.index} ({i.kind})" for i in res.issues[:10])
                     + (" …" if len(res.issues) > 10 else ""))
        n_flagged, metres = flagged_motion(res)
        if n_flagged:
            lines.append(f"{n_flagged} flagged pair(s): the model moved the pose {metres:.3f} m over them"
                         + (" (zero: the pose held still there)" if metres < 1e-6 else ""))
    return "\n".join(lines)


def flagged_motion(res: InferResult) -> tuple[int, float]:
    """(number of flagged pairs, metres the model's motion moved the pose over them): a frame that
    was not used flags both its pairs, a failed pair itself."""
    frames_out = (PairStatus.UNREADABLE_FRAME.value, PairStatus.FRAME_SIZE_MISMATCH.value)
    flagged: set[int] = set()
    for issue in res.issues:
        flagged |= {issue.index - 1, issue.index} if issue.kind in frames_out else {issue.index - 1}
    idx = [k for k in sorted(flagged) if 0 <= k < len(res.motions)]
    return len(idx), float(np.linalg.norm(res.motions[idx, :3], axis=1).sum()) if idx else 0.0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vo-infer", description="Streaming visual odometry: a video or image folder "
                                "→ a trajectory file, one pose appended per frame.")
    p.add_argument("--model", required=True, help="train-lstm run folder, model.pt, or an export-model .onnx file")
    p.add_argument("--input", required=True, help="video file | image folder | KIND:PATH (kitti:, tum:, euroc:, …)")
    p.add_argument("--calib", help="calibration file (KITTI calib.txt with P0, a 3x3 K, or 'fx fy cx cy')")
    for k in ("fx", "fy", "cx", "cy"):
        p.add_argument(f"--{k}", type=guards.positive_float if k in ("fx", "fy") else guards.finite_float,
                       help="intrinsics in pixels (all four, instead of --calib)")
    p.add_argument("--times", help="image folder: one timestamp (s) per image (default: a times.txt beside "
                                   "or above the images, else i/fps)")
    p.add_argument("--fps", type=guards.positive_float, help="frame rate when there are no timestamps (folder default 10; video: "
                                             "the container's)")
    p.add_argument("--out", required=True, type=Path, help="trajectory file to write")
    p.add_argument("--format", choices=[f.value for f in TrajectoryFormat], default=TrajectoryFormat.TUM.value)
    p.add_argument("--backend", choices=[b.value for b in Backend], help="default: onnx for .onnx, else torch")
    p.add_argument("--preset", help="extraction preset (sift, orb, … or a YAML file); default: the model's own")
    p.add_argument("--threads", type=guards.threads, default=1, help="OpenCV and model threads (default 1: one core)")
    p.add_argument("--camera-height", type=guards.positive_float, default=1.65, metavar="M",
                   help="camera height above the road in metres (default %(default)s: KITTI's car); the model "
                        "measures steps in camera heights, so this sets the trajectory's scale")
    p.add_argument("--scale", type=guards.scale, default=None,
                   help="resize frames by this factor first (intrinsics follow); default: to the width of the "
                        "model's training images, which the model expects")
    p.add_argument("--max-frames", type=guards.int_at_least(2, "two frames make the first pair"),
                   help="stop after this many frames")
    p.add_argument("--no-progress", action="store_true", help="no live progress line")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _main(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    input_path = args.input.partition(":")[2] if args.input.partition(":")[0].lower() in {k.value for k in SourceKind} \
        else args.input
    for out in (args.out, args.out.with_name(args.out.name + ".json")):
        guards.refuse_output_among_inputs(out, [input_path, *guards.model_files(args.model), args.calib, args.times])
    reader = open_input(args.input, args.calib, args.fx, args.fy, args.cx, args.cy, args.times, args.fps)
    res = infer(args.model, reader, args.out, args.format, args.backend, args.preset, args.threads,
                progress=False if args.no_progress else None, max_frames=args.max_frames,
                camera_height=args.camera_height, scale=args.scale)
    print(format_report(res))
    return 0


def cli(argv: Sequence[str] | None = None) -> int:
    return run_cli(build_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
