"""Streaming visual odometry over one camera: push a frame, get its pose.

A :class:`VOModel` is a motion model ready to stream: its stepper (:mod:`pairvo.models.stepper`), the
feature spec it was trained on and the extraction preset it expects (:func:`resolve_feature_config`),
and the frame size it wants (:meth:`VOModel.frame_scale`). A :class:`VOSession` runs one sequence
through it: each :meth:`VOSession.push` describes the frame and matches it to the previous one
(:class:`pairvo.features.pair.PairStream`, the code ``extract-features`` runs), turns the pair into the
model's inputs (:func:`pairvo.models.sentences.pair_tensors`, the streaming twin of the Parquet loader), steps
the LSTM with its carried state and composes ``pose_{t+1} = pose_t · pose_from_6dof(motion_t)``;
:meth:`VOSession.close` hands over the whole trajectory (:class:`SessionResult`).

A frame that cannot be used, or a pair whose geometry fails, is reported once and still gets a
pose: the model sees the pair's status columns and carries on from its state, as in training.
Over a pair without image motion (``no_motion``) the pose holds still
and over a pair whose geometry failed it moves by the last supported step, decaying
(:func:`pairvo.models.motion_rules.trajectory_steps`, the rule offline prediction applies too).
Stage timing goes through an optional :class:`pairvo.core.timing.StageClock`: the session times
``detect``, ``match``, ``psc_ransac``, ``road`` (the photometric road sweep; these four inside the
PairStream), ``pair_other``, ``tensors`` and ``lstm``.
"""

from __future__ import annotations

import logging
import os
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pairvo import configs
from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.geometry import pose_from_6dof
from pairvo.core.limits import MAX_SCALE, check_camera_height
from pairvo.core.timing import StageClock, timed
from pairvo.features.pair import FeatureConfig, PairResult, PairStream, flag_frame_size_mismatch
from pairvo.features.preset import load_feature_preset
from pairvo.features.road_plane import RoadTracker
from pairvo.features.schema import SCHEMA_VERSION, PairStatus

from .feature_spec import check_spec, settings_differ
from .motion_rules import HELD_STILL, ROTATION_ONLY, StepRule
from .pretrained import read_card
from .sentences import pair_tensors
from .stepper import Backend, MotionStepper, load_stepper, resolve_model, stepper_backend

logger = logging.getLogger("pairvo.infer")  # what the session reports is vo-infer's report

#: pair statuses worth a report: the geometry failed and the pose rests on the model's state alone
FAILED = (PairStatus.TOO_FEW_MATCHES, PairStatus.TOO_FEW_INLIERS, PairStatus.DEGENERATE)
#: what happens to the pose over a flagged pair (README "What pairvo does with bad input")
FLAGGED_NOTE = (
    "the pose moves by the last supported step, decaying, for a flagged pair (the end-of-run summary says how far)"
)
#: the stages the PairStream times itself (``pair_other`` is the rest of its work)
FEATURE_STAGES = ("detect", "match", "psc_ransac", "road")
#: the stages a session times, in pipeline order
SESSION_STAGES = (*FEATURE_STAGES, "pair_other", "tensors", "lstm")

#: how far (relative) the frame width may be from the model's training width without resizing:
#: the model's pixel-valued inputs are divided by the focal length, so a few per cent do not
#: matter, while resampling by such a factor only blurs and re-samples the keypoints
RESIZE_TOLERANCE = 0.05


# ---------------------------------------------------------------------------------------------- the model


def resolve_feature_config(meta: dict[str, Any], preset: str | os.PathLike | None = None) -> FeatureConfig:
    """The extraction preset the model was trained on, from its metadata or checked against it.

    Order: ``preset`` when given (refused unless it is the model's); else the stored
    ``feature_config``; else the extraction preset (``configs.names("extract")``) whose
    fingerprint is the model's ``features_fingerprint``. ConfigError when none fits.
    """
    stored = meta.get("feature_config")
    stored_conf = FeatureConfig.from_dict(stored, "model metadata feature_config") if stored else None
    wanted = meta.get("features_fingerprint")
    if preset is not None:
        conf, chunk = load_feature_preset(preset)
        if stored_conf is not None:
            if settings_differ(stored_conf, conf):  # the one compatibility rule: by content, any chunk size
                raise ConfigError(
                    f"preset {conf.name!r} is not the one the model was trained on "
                    f"({stored_conf.name!r}): drop --preset or pass --preset {stored_conf.name}"
                )
        elif wanted is not None and conf.fingerprint(chunk_frames=chunk) != wanted:
            raise ConfigError(
                f"preset {conf.name!r} (fingerprint {conf.fingerprint(chunk_frames=chunk)}) is not "
                f"the one the model was trained on (features fingerprint {wanted})"
            )
        return conf
    if stored_conf is not None:
        return stored_conf
    known = configs.names("extract")
    for name in known:
        conf, chunk = load_feature_preset(name)
        if wanted is not None and conf.fingerprint(chunk_frames=chunk) == wanted:
            logger.info("features fingerprint %s is preset %r", wanted, conf.name)
            return conf
    raise ConfigError(
        f"the model's metadata does not say which extraction preset it was trained on "
        f"(features fingerprint {wanted}, no extraction preset of {known} matches): "
        "pass --preset NAME|FILE"
    )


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


def is_unit_scale(scale: float) -> bool:
    """True when resizing by ``scale`` would leave the frames as they are."""
    return abs(scale - 1.0) <= 1e-9


class VOModel:
    """A motion model ready to stream: ``stepper``, its ``backend``, ``meta`` (the model's metadata),
    ``spec`` (the feature spec it was trained on, checked against this pairvo's columns) and
    ``conf`` (the extraction preset it expects). ``source`` names the model in error messages.
    ``path``: the file or folder it was loaded from (None for a stepper handed in); ``shipped``:
    for a shipped model (:mod:`pairvo.models.pretrained`) its ``name`` and its card's ``run_fingerprint``,
    else None."""

    def __init__(
        self, stepper: MotionStepper, preset: str | os.PathLike | None = None, source: str | os.PathLike | None = None
    ):
        self.stepper = stepper
        self.path: Path | None = None
        self.shipped: dict[str, Any] | None = None
        self.backend: Backend = stepper_backend(stepper)
        self.meta: dict[str, Any] = stepper.meta
        name = str(stepper if source is None else source)
        self.source = name
        spec = self.meta.get("feature_spec")
        if not spec:
            raise InputError(name, "the model has no feature_spec metadata; retrain with train-lstm")
        check_spec(spec, SCHEMA_VERSION, name)
        self.spec: dict[str, Any] = spec
        self.conf = resolve_feature_config(self.meta, preset)
        self.tokens_per_pair = int(spec["tokens_per_pair"])

    @classmethod
    def load(
        cls,
        model: str | os.PathLike | MotionStepper | None,
        backend: Backend | str | None = None,
        preset: str | os.PathLike | None = None,
        threads: int | None = 1,
    ) -> VOModel:
        """``model``: a run folder, ``model.pt``, ``.onnx``, a shipped model's name (see
        :func:`~pairvo.models.stepper.resolve_model`; None: the default shipped model) or a ready
        :class:`~pairvo.models.stepper.MotionStepper`."""
        if not (model is None or isinstance(model, (str, os.PathLike))):
            return cls(model, preset, str(model))
        choice = resolve_model(model, backend)
        vo = cls(load_stepper(choice.path, backend, threads), preset, str(choice.path))
        vo.path = choice.path
        if choice.shipped is not None:
            card = read_card(choice.shipped)
            # the card says which training run made the weights; the model's own metadata says the same
            run_fp = card.get("run_fingerprint") or vo.meta.get("run_fingerprint")
            vo.shipped = {"name": choice.shipped, "run_fingerprint": run_fp}
        return vo

    def frame_scale(self, width: int, height: int, scale: float | None = None, where: Any = None) -> float:
        """The factor ``width``×``height`` frames are resized by before they reach the model:
        ``scale`` when given, else :func:`resize_factor` towards the width of the model's training
        images (``spec['camera']``; models without one: 1). Frames that would need more than
        :data:`pairvo.core.limits.MAX_SCALE` for that are refused (InputError naming ``where``, the source)."""
        if scale is None:
            camera = self.spec.get("camera") or {}
            scale = resize_factor(width, int(camera["width"])) if camera.get("width") and width else 1.0
            if scale > MAX_SCALE:  # the limit --scale has: an upscale that far invents every detail
                raise InputError(
                    where,
                    f"the frames are {width}x{height} px, too small for this model: it expects frames about "
                    f"{int(camera['width'])} px wide (its training images') and would have to upscale these "
                    f"{scale:.1f}x, more than the {MAX_SCALE:g}x allowed; give frames at least "
                    f"{int(np.ceil(int(camera['width']) / MAX_SCALE))} px wide",
                )
            if not is_unit_scale(scale):
                logger.info(
                    "resizing %dx%d frames by %.4f towards the model's training width %d (--scale overrides)",
                    width,
                    height,
                    scale,
                    int(camera["width"]),
                )
        if not (np.isfinite(scale) and scale > 0):
            raise InputError(None, f"scale must be a positive number, got {scale}")
        return float(scale)


# ---------------------------------------------------------------------------------------------- the session


@dataclass
class FrameIssue:
    """A frame reported once: unreadable, or its pair with the previous frame failed."""

    index: int
    kind: str  # "unreadable_frame" or a failed PairStatus value
    message: str | None  # None: a wrong-size frame pushed without a reason


@dataclass(frozen=True)
class PoseStep:
    """What one :meth:`VOSession.push` gave: frame ``index``'s ``pose`` (4, 4) camera-to-world;
    ``motion`` (6,) the model's step from the previous frame in metres and radians, and ``status``
    the pair's status (both None for the first frame); ``issues`` reported for this frame."""

    index: int
    timestamp: float
    pose: np.ndarray
    motion: np.ndarray | None
    status: PairStatus | None
    issues: tuple[FrameIssue, ...] = ()


@dataclass
class SessionResult:
    """A whole stream: ``poses`` (F, 4, 4) camera-to-world, one per frame (first = identity);
    ``timestamps`` (F,); ``motions`` (F−1, 6) the steps composed: the model's outputs (metres:
    scaled by ``camera_height_m``) as :class:`pairvo.models.motion_rules.StepRule` makes them steps (zero over
    the pairs held still, rotation only over the unobservable ones, the last supported step decaying
    over the failed ones); ``status`` pair status → count; ``issues`` the frames reported."""

    poses: np.ndarray
    timestamps: np.ndarray
    motions: np.ndarray
    status: dict[str, int]
    issues: list[FrameIssue]
    camera_height_m: float = float("nan")
    #: each pair's status, in order (F−1,)
    pair_status: tuple[str, ...] = ()
    #: the ok pairs without a metric cue (their length the last supported one, decaying) and those
    #: whose step the road cue's bound moved (:class:`pairvo.models.motion_rules.StepRule`)
    no_scale: tuple[int, ...] = ()
    bounded: tuple[int, ...] = ()
    #: the pairs whose road sweep kept the camera's own vehicle out (:mod:`pairvo.features.body_mask`),
    #: and the most of the frame's height it covered (with its margin), in any column
    body_pairs: tuple[int, ...] = ()
    body_share: float = 0.0

    @property
    def n_poses(self) -> int:
        return len(self.poses)

    def _moved(self, idx: list[int]) -> tuple[int, float, float]:
        """(len(idx), metres and degrees the pose moved and turned over the pairs ``idx``)."""
        if not idx:
            return 0, 0.0, 0.0
        steps = self.motions[idx]
        return (
            len(idx),
            float(np.linalg.norm(steps[:, :3], axis=1).sum()),
            float(np.degrees(np.linalg.norm(steps[:, 3:], axis=1)).sum()),
        )

    def flagged_motion(self) -> tuple[int, float, float]:
        """(number of flagged pairs, metres and degrees the pose moved and turned over them, by the
        decaying last supported step of :mod:`pairvo.models.motion_rules`): a frame that
        was not used flags both its pairs, a failed pair itself."""
        frames_out = (PairStatus.UNREADABLE_FRAME.value, PairStatus.FRAME_SIZE_MISMATCH.value)
        flagged: set[int] = set()
        for issue in self.issues:
            flagged |= {issue.index - 1, issue.index} if issue.kind in frames_out else {issue.index - 1}
        return self._moved([k for k in sorted(flagged) if 0 <= k < len(self.motions)])

    def unobservable_motion(self) -> tuple[int, float, float]:
        """(pairs whose translation is unobservable (:data:`pairvo.models.motion_rules.ROTATION_ONLY`),
        metres and degrees the pose moved and turned over them)."""
        kinds = {s.value for s in ROTATION_ONLY}
        return self._moved([k for k, s in enumerate(self.pair_status) if s in kinds and k < len(self.motions)])

    def no_scale_motion(self) -> tuple[int, float, float]:
        """(ok pairs without a metric cue, metres and degrees the pose moved and turned over them)."""
        return self._moved([k for k in self.no_scale if k < len(self.motions)])

    @property
    def held_still(self) -> int:
        """How many pairs the pose held still over (no image motion: :data:`pairvo.models.motion_rules.HELD_STILL`)."""
        return sum(self.status.get(s.value, 0) for s in HELD_STILL)

    @property
    def n_pairs(self) -> int:
        return len(self.motions)


class VOSession:
    """One camera's frames through ``model``, in order.

    ``K`` (3, 3): the intrinsics of the frames as pushed (after any resize). ``camera_height_m``:
    the camera's height above the road in metres (1.65 is KITTI's car; the range is
    :data:`pairvo.core.limits.CAMERA_HEIGHT_RANGE`); the model works in units of it, so it is the only
    metric input: twice the height, twice the path. ``clock``: times the :data:`SESSION_STAGES`
    of every push (the caller times its own stages on it and takes them).
    """

    def __init__(
        self,
        model: VOModel,
        K: np.ndarray,
        camera_height_m: float = DEFAULT_CAMERA_HEIGHT_M,
        clock: StageClock | None = None,
    ):
        self.model, self.clock = model, clock
        self.camera_height_m = check_camera_height(camera_height_m, "camera_height")
        self.stream = PairStream(K, model.conf, clock=clock)
        self.road = RoadTracker()  # the road cue's state, tracked over the stream as offline over a sequence
        self.rule = StepRule()  # motions → steps, carrying the last supported step over failed pairs
        self.pose = np.eye(4)
        self._poses: list[np.ndarray] = []
        self._stamps: list[float] = []
        self._motions: list[np.ndarray] = []
        self._issues: list[FrameIssue] = []
        self._status: Counter = Counter()
        self._pair_status: list[str] = []
        self._prev_wrong_size = False
        #: called once a push with (the step, the frame as pushed, the pair it closed or None), after
        #: the pose is made (a viewer: :mod:`pairvo.pipelines.common.viewer`); it must only read them
        self.observer: Callable[[PoseStep, np.ndarray | None, PairResult | None], None] | None = None

    def _feature_seconds(self) -> float:
        return sum(self.clock.now.get(s, 0.0) for s in FEATURE_STAGES) if self.clock is not None else 0.0

    def _frame_issue(self, index: int, error: str | None, wrong_size: bool) -> FrameIssue | None:
        if wrong_size:
            logger.warning("frame %d not used: %s; %s", index, error, FLAGGED_NOTE)
            return FrameIssue(index, PairStatus.FRAME_SIZE_MISMATCH.value, error)
        if error is not None:
            logger.warning(
                "frame %d skipped: %s; its pairs are flagged unreadable_frame, %s", index, error, FLAGGED_NOTE
            )
            return FrameIssue(index, PairStatus.UNREADABLE_FRAME.value, error)
        return None

    def push(
        self, frame: np.ndarray | None, timestamp: float, error: str | None = None, wrong_size: bool = False
    ) -> PoseStep:
        """Frame (H, W) uint8 at ``timestamp`` s → its pose. ``frame=None`` with ``error`` (why)
        is a frame that could not be read; ``wrong_size``: it has another size than the sequence's
        (as :meth:`~pairvo.pipelines.readers.SequenceReader.try_read_image` reports): its pairs are
        flagged ``frame_size_mismatch``."""
        index = len(self._poses)
        issues = [i for i in (self._frame_issue(index, error, wrong_size),) if i is not None]
        t0, features_before = time.perf_counter(), self._feature_seconds()
        result = self.stream.push(frame, index, timestamp, error=error)
        if result is not None and (wrong_size or self._prev_wrong_size):
            result = flag_frame_size_mismatch(result)
        self._prev_wrong_size = wrong_size
        if self.clock is not None:  # the PairStream's own work beside the stages it times
            spent = time.perf_counter() - t0 - (self._feature_seconds() - features_before)
            self.clock.add("pair_other", max(spent, 0.0))
        motion = None
        if result is not None:
            self._status[result.status.value] += 1
            self._pair_status.append(result.status.value)
            if result.status in FAILED:
                msg = (
                    f"pair {index - 1}→{index}: {result.status.value} ({result.row['n_matches']} matches, "
                    f"{result.row['n_psc_inliers']} PSC inliers)"
                )
                issues.append(FrameIssue(index, result.status.value, msg))
                logger.warning("frame %d: %s; %s", index, msg, FLAGGED_NOTE)
            with timed(self.clock, "tensors"):
                tokens, mask, pairs = pair_tensors(result, self.model.tokens_per_pair, self.road)
            with timed(self.clock, "lstm"):
                motion = self.model.stepper.step(tokens, mask, pairs).copy()
                motion[:3] *= self.camera_height_m  # the model's unit is the camera height
            # held still without image motion, the last supported step over failed geometry; a
            # non-finite motion stops the stream before its pose is written
            motion = self.rule.steps(
                motion, pairs, self.model.source, first_pair=index - 1, heights=self.camera_height_m
            )
            self._motions.append(motion)
            self.pose = self.pose @ pose_from_6dof(motion)
        self._poses.append(self.pose)
        self._stamps.append(float(timestamp))
        self._issues += issues
        step = PoseStep(
            index, float(timestamp), self.pose, motion, None if result is None else result.status, tuple(issues)
        )
        if self.observer is not None:
            self.observer(step, frame, result)
        return step

    def run(self, frames: Iterable[tuple[np.ndarray | None, float, str | None, bool]]) -> Iterator[PoseStep]:
        """:meth:`push` each of ``frames``, ``(image or None, timestamp, error, wrong_size)`` in
        order (:func:`pairvo.pipelines.common.streaming.frames` reads them from a source), yielding each
        pose as it is made."""
        for image, timestamp, error, wrong_size in frames:
            yield self.push(image, timestamp, error=error, wrong_size=wrong_size)

    def close(self) -> SessionResult:
        """The stream so far: every pose, motion, status count and reported frame."""
        return SessionResult(
            np.array(self._poses).reshape(-1, 4, 4),
            np.asarray(self._stamps, np.float64),
            np.array(self._motions).reshape(-1, 6),
            dict(sorted(self._status.items())),
            list(self._issues),
            self.camera_height_m,
            tuple(self._pair_status),
            tuple(self.rule.no_scale),
            tuple(self.rule.bounded),
            tuple(self.stream.body_pairs),
            self.stream.body_share,
        )
