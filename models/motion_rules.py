"""From the model's motions to the trajectory's steps: the one rule both paths apply.

The network outputs a motion for every pair, whatever its inputs. Over a pair whose status is
``no_motion`` (:mod:`pairvo.features.psc_ransac`: the median flow is below ``min_flow_px``, the two frames
are the same picture) there is nothing to estimate: the output there is the model's learned prior
(the speed it saw most in training), not evidence, and composing it moves a camera that stands
still (a frozen feed, a stop at the lights) by metres. So the pose holds still over those pairs:
their step is exactly zero, translation and rotation. The LSTM still steps over them, carrying
its state, so the pairs after a stop are estimated as before.

Over a ``pure_rotation`` pair (the two-view model selection chose the rotation-only model:
:func:`pairvo.features.psc_ransac.select_model`) the image motion is explained by a rotation alone, so
the translation is not observed and the learned output there is again a prior, not evidence.
The step takes the pair's own rotation (the rotation-only model's, the pair inputs' ``e_r``) and
zero translation: the evidence says the camera turned in place, and a constant learned step would
invent a path (a panning camera "walking" metres). The network's motion is still computed, so the
LSTM state carries on. When the pair has no rotation (never for a ``pure_rotation`` pair; guarded
for a damaged input) the step is held still like ``no_motion``.

Over a pair whose geometry failed (:data:`UNSUPPORTED`: too few matches or inliers, no
two-view solution, a frame that could not be used) the image moves but the pair says nothing
about how far, so the translation is not the network's either: it is the last supported step (the
last ``ok`` pair's translation, zero after a stop or a turn in place, or before any ``ok`` pair)
decaying with the time since, by half every :data:`UNSUPPORTED_HALF_LIFE_S` seconds (the pairs'
own ``dt``). A short failure (a blurred frame, a burst of glare) keeps the car's speed; a long one
(a covered lens, a dark tunnel) moves the pose by at most the last speed × 1.44 half-lives, where
a learned constant step would walk on forever. The rotation is the pair's own where it has one;
where it has none it is the last supported rotation (the last ``ok`` or ``pure_rotation`` pair's,
zero after a stop), decaying alike, so a turn that was going on goes on. The network's own rotation
there was no better than none: trained with frames read as unreadable
(:class:`pairvo.models.data.FrameDrop`) it still missed the true rotation by as much as a zero
rotation does, and the last supported one by 3–15× less (rendered test sequences,
``benchmarks/bench_dropped_frames.py``).

Over an ``ok`` pair (:data:`SUPPORTED`) the translation's direction is E's, and its length is
bounded by the road cue's metric evidence: the fused road step (``road_step_fused``: the road plane
fused with the scale carried through tracked points, :mod:`pairvo.features.carried_scale`) × the
camera height. Where that cue exists the step stays within ``e^±b`` of it, ``b = min(1, 3 σ)`` with
σ the cue's own log uncertainty (:data:`FUSED_BOUND_SIGMAS`, :data:`FUSED_BOUND_LOG_MAX`): the bound
the shipped models already put on the learned ratio they apply to the cue, now also on the free step
a model outputs where the sparse road support behind the cue is low (its ``ground_min_count``
gate). That free step was never trained away from driving: a handheld camera turning in a park,
1 cm a frame, got 0.3–0.6 m steps from it while the road cue read 1–2 cm, and a model trained on
day scenes read night steps 20–50 % short (``benchmarks/README.md``, *Motions without parallax*).
Where no metric cue exists at all (no road seen yet, and nothing carried) the length is not
observed either: it is the last bounded step's, decaying as over a failed pair (zero before any),
along the pair's own direction. ``heights`` (the camera height, m, per pair or one for all) turns
the cue's camera heights into metres.

Streaming (:class:`pairvo.models.session.VOSession`, torch and onnx alike) and offline
(``evaluate``, the scenario report) both turn motions into steps with :func:`trajectory_steps`,
so their trajectories agree (:class:`StepRule` carries the last supported step from one pair to
the next for a stream). It also refuses a non-finite motion, so no NaN pose is ever written.
Statuses that may join :data:`HELD_STILL` or :data:`ROTATION_ONLY` later (other unobservable
steps) only need adding there.
"""

from __future__ import annotations

import os

import numpy as np

from pairvo.core.constants import KITTI_FRAME_INTERVAL_S
from pairvo.core.errors import InputError
from pairvo.features.schema import PairStatus

from .feature_spec import PAIR_FEATURES

#: pair statuses over which the pose holds still: no image motion, so nothing to estimate
HELD_STILL = (PairStatus.NO_MOTION,)
#: pair statuses whose step is the pair's own rotation and no translation: the translation is unobservable
ROTATION_ONLY = (PairStatus.PURE_ROTATION,)
#: pair statuses whose translation is the last supported step, decaying: the geometry failed
UNSUPPORTED = (
    PairStatus.TOO_FEW_MATCHES,
    PairStatus.TOO_FEW_INLIERS,
    PairStatus.DEGENERATE,
    PairStatus.UNREADABLE_FRAME,
    PairStatus.FRAME_SIZE_MISMATCH,
)
#: the pair status whose translation is evidence (E's direction, the road cue's or the network's length)
SUPPORTED = PairStatus.OK
#: seconds over which the last supported step halves across pairs whose geometry failed
UNSUPPORTED_HALF_LIFE_S = 1.0
#: an ``ok`` pair's step stays within e^±min(FUSED_BOUND_LOG_MAX, FUSED_BOUND_SIGMAS · σ) of the fused road
#: step: the shipped models' own bound on their learned ratio (``ground_ratio_sigmas`` of
#: :func:`pairvo.models.feature_spec.default_net_config`, ``ground_log_ratio_max`` of its NetConfig)
FUSED_BOUND_SIGMAS = 3.0
FUSED_BOUND_LOG_MAX = 1.0
#: a step this close to the bound (relative) is inside it: the network computes its ratio in float32
_BOUND_TOLERANCE = 1e-6
#: their one-hot columns among the model's pair inputs (:data:`pairvo.models.feature_spec.PAIR_FEATURES`)
_HELD_STILL_COLUMNS = [PAIR_FEATURES.index(f"status_{s.value}") for s in HELD_STILL]
_ROTATION_ONLY_COLUMNS = [PAIR_FEATURES.index(f"status_{s.value}") for s in ROTATION_ONLY]
_UNSUPPORTED_COLUMNS = [PAIR_FEATURES.index(f"status_{s.value}") for s in UNSUPPORTED]
_SUPPORTED_COLUMN = PAIR_FEATURES.index(f"status_{SUPPORTED.value}")
_DT_COLUMN = PAIR_FEATURES.index("dt")
#: the pair inputs holding the pair's rotation vector (rad) and whether it is valid
_ROTATION_COLUMNS = [PAIR_FEATURES.index(c) for c in ("e_rx", "e_ry", "e_rz")]
_ROT_VALID_COLUMN = PAIR_FEATURES.index("rot_valid")
#: the fused road step (camera heights; 0 where there is none) and its log uncertainty
_FUSED_STEP_COLUMN = PAIR_FEATURES.index("road_step_fused")
_FUSED_SIGMA_COLUMN = PAIR_FEATURES.index("road_step_fused_sigma")


def _has_status(pairs: np.ndarray, columns: list[int]) -> np.ndarray:
    """(P, Fp) or (Fp,) pair inputs → (P,) or 0-d bool: the pair's status one-hot is set in one of ``columns``."""
    return np.asarray((np.asarray(pairs)[..., columns] > 0.5).any(axis=-1))


def held_still(pairs: np.ndarray) -> np.ndarray:
    """(P, Fp) pair inputs (the model's, as :func:`pairvo.models.sentences.pair_features` makes them) →
    (P,) bool: True where the pair's status is one of :data:`HELD_STILL`. (Fp,) → a 0-d array."""
    return _has_status(pairs, _HELD_STILL_COLUMNS)


def rotation_only(pairs: np.ndarray) -> np.ndarray:
    """(P, Fp) pair inputs → (P,) bool: True where the pair's status is one of :data:`ROTATION_ONLY`
    (translation unobservable). (Fp,) → a 0-d array."""
    return _has_status(pairs, _ROTATION_ONLY_COLUMNS)


def unsupported(pairs: np.ndarray) -> np.ndarray:
    """(P, Fp) pair inputs → (P,) bool: True where the pair's status is one of :data:`UNSUPPORTED`
    (the geometry failed). (Fp,) → a 0-d array."""
    return _has_status(pairs, _UNSUPPORTED_COLUMNS)


def rotation_by_rule(pairs: np.ndarray) -> np.ndarray:
    """(P, Fp) pair inputs → (P,) bool: True where :class:`StepRule` gives the pair's rotation (the
    last supported one, decaying): an :func:`unsupported` pair without a rotation of its own. (Fp,)
    → a 0-d array."""
    pairs = np.asarray(pairs)
    return np.asarray(unsupported(pairs) & ~(pairs[..., _ROT_VALID_COLUMN] > 0.5))


def fused_step_bounds(pairs: np.ndarray, heights: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P, Fp) pair inputs and the camera heights (m; (P,) or one) → the (P,) lower and upper
    bound (m) an ``ok`` pair's step length keeps to (the module docstring), NaN where the pair has
    no fused road step."""
    pairs = np.asarray(pairs, np.float64).reshape(-1, len(PAIR_FEATURES))
    cue = pairs[:, _FUSED_STEP_COLUMN] * np.asarray(heights, np.float64)
    cue = np.where(np.isfinite(cue) & (cue > 0), cue, np.nan)
    sigma = np.nan_to_num(pairs[:, _FUSED_SIGMA_COLUMN], nan=FUSED_BOUND_LOG_MAX / FUSED_BOUND_SIGMAS)
    b = np.minimum(FUSED_BOUND_LOG_MAX, FUSED_BOUND_SIGMAS * np.maximum(sigma, 0.0))
    return cue * np.exp(-b), cue * np.exp(b)


class StepRule:
    """:func:`trajectory_steps` over a stream, pair after pair: it carries the last supported
    step (translation and rotation) and the time since it, so a sequence stepped in pieces gets
    the steps it gets whole."""

    def __init__(self) -> None:
        #: the last supported step [t (m), rotation vector (rad)], zero before any
        self.last = np.zeros(6)
        self.since = 0.0  # seconds of unsupported pairs since it
        self.n_pairs = 0  # pairs stepped so far
        #: the ok pairs (numbered from the first stepped) whose length had no metric cue, and those
        #: whose step the fused road cue's bound moved
        self.no_scale: list[int] = []
        self.bounded: list[int] = []

    def _decayed(self, dt: float) -> np.ndarray:
        """The last supported step decayed by one more pair of ``dt`` seconds without support."""
        self.since += dt if np.isfinite(dt) and dt > 0 else KITTI_FRAME_INTERVAL_S  # no dt recorded
        return self.last * 0.5 ** (self.since / UNSUPPORTED_HALF_LIFE_S)

    def steps(
        self,
        motion: np.ndarray,
        pairs: np.ndarray,
        model: str | os.PathLike | None = None,
        first_pair: int = 0,
        *,
        heights: float | np.ndarray,
    ) -> np.ndarray:
        """:func:`trajectory_steps` of the next pairs, continuing from the pairs stepped before."""
        steps = _observed_steps(motion, pairs, model, first_pair)
        flat, inputs = steps.reshape(-1, 6), np.asarray(pairs, np.float64).reshape(-1, len(PAIR_FEATURES))
        failed, borrowed = unsupported(inputs), rotation_by_rule(inputs)
        supported = inputs[:, _SUPPORTED_COLUMN] > 0.5
        lo, hi = fused_step_bounds(inputs, heights)
        for k in range(len(flat)):
            length = float(np.linalg.norm(flat[k, :3]))
            if failed[k]:
                decayed = self._decayed(float(inputs[k, _DT_COLUMN]))
                flat[k, :3] = decayed[:3]
                if borrowed[k]:
                    flat[k, 3:] = decayed[3:]
            elif supported[k] and not np.isfinite(lo[k]):
                # moving along E's direction, but no metric cue says how far: the last length, decaying
                carried = float(np.linalg.norm(self._decayed(float(inputs[k, _DT_COLUMN]))[:3]))
                flat[k, :3] = flat[k, :3] * (carried / length) if length > 0 else 0.0
                self.no_scale.append(self.n_pairs + k)
            else:
                if (
                    supported[k]
                    and length > 0
                    and not lo[k] * (1 - _BOUND_TOLERANCE) <= length <= hi[k] * (1 + _BOUND_TOLERANCE)
                ):
                    flat[k, :3] *= min(max(length, lo[k]), hi[k]) / length
                    self.bounded.append(self.n_pairs + k)
                # an ok pair is the new support; a turn in place supports its rotation and no
                # translation; a stop says the camera stands
                self.last = flat[k].copy()
                if not supported[k]:
                    self.last[:3] = 0.0
                self.since = 0.0
        self.n_pairs += len(flat)
        return steps


def trajectory_steps(
    motion: np.ndarray,
    pairs: np.ndarray,
    model: str | os.PathLike | None = None,
    first_pair: int = 0,
    *,
    heights: float | np.ndarray,
) -> np.ndarray:
    """The model's ``motion`` (P, 6) — or (6,) for one pair — in metres and radians, for the
    pairs whose inputs are ``pairs`` (P, Fp) or (Fp,), in order from a sequence's start, with the
    camera ``heights`` (m, (P,) or one) → the steps the trajectory composes: a copy, zero over the
    pairs :func:`held_still` marks, over the pairs :func:`rotation_only` marks zero translation
    with the pair's own rotation (its inputs' ``e_r``; zero if it has none), over the pairs
    :func:`unsupported` marks the last supported step decaying (:class:`StepRule`; a stream keeps
    one): its translation, and its rotation where the pair has none of its own; over an ``ok``
    pair the length within the fused road cue's bound (:func:`fused_step_bounds`), or, without a
    cue, the last supported length decaying.

    InputError naming ``model`` (and the pair, numbered from ``first_pair``) when a motion is NaN
    or infinite: the inputs are finite and the camera height is range-checked, so only the model
    (damaged or diverged weights) can produce one, and a NaN step would make every later pose NaN.
    """
    return StepRule().steps(motion, pairs, model, first_pair, heights=heights)


def _observed_steps(
    motion: np.ndarray, pairs: np.ndarray, model: str | os.PathLike | None, first_pair: int
) -> np.ndarray:
    """:func:`trajectory_steps` without the unsupported pairs' rule: the held-still and
    rotation-only pairs' steps, and the finiteness check."""
    steps = np.array(motion, dtype=np.float64, copy=True)
    bad = ~np.isfinite(steps.reshape(-1, 6)).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad)) + int(first_pair)
        raise InputError(
            model,
            f"the model gave a non-finite motion (NaN or inf) for pair {k}→{k + 1}: its weights are damaged "
            "or diverged; no pose past it is written",
        )
    pairs = np.asarray(pairs, dtype=np.float64)
    turn = rotation_only(pairs)
    steps[turn] = 0.0
    has_rotation = pairs[..., _ROT_VALID_COLUMN] > 0.5
    steps[turn & has_rotation, 3:] = pairs[..., _ROTATION_COLUMNS][turn & has_rotation]
    steps[held_still(pairs)] = 0.0
    return steps
