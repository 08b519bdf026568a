"""From the model's motions to the trajectory's steps: the one rule both paths apply.

The network outputs a motion for every pair, whatever its inputs. Over a pair whose status is
``no_motion`` (:mod:`features.psc_ransac`: the median flow is below ``min_flow_px``, the two frames
are the same picture) there is nothing to estimate: the output there is the model's learned prior
(the speed it saw most in training), not evidence, and composing it moves a camera that stands
still (a frozen feed, a stop at the lights) by metres. So the pose holds still over those pairs:
their step is exactly zero, translation and rotation. The LSTM still steps over them, carrying
its state, so the pairs after a stop are estimated as before.

Over a ``pure_rotation`` pair (the two-view model selection chose the rotation-only model:
:func:`features.psc_ransac.select_model`) the image motion is explained by a rotation alone, so
the translation is not observed and the learned output there is again a prior, not evidence.
The step takes the pair's own rotation (the rotation-only model's, the pair inputs' ``e_r``) and
zero translation: the evidence says the camera turned in place, and a constant learned step would
invent a path (a panning camera "walking" metres). The network's motion is still computed, so the
LSTM state carries on. When the pair has no rotation (never for a ``pure_rotation`` pair; guarded
for a damaged input) the step is held still like ``no_motion``.

Streaming (:class:`models.session.VOSession`, torch and onnx alike) and offline
(``evaluate``, the scenario report) both turn motions into steps with :func:`trajectory_steps`,
so their trajectories agree. It also refuses a non-finite motion, so no NaN pose is ever written.
Statuses that may join :data:`HELD_STILL` or :data:`ROTATION_ONLY` later (other unobservable
steps) only need adding there.
"""

from __future__ import annotations

import os

import numpy as np

from core.errors import InputError
from features.schema import PairStatus

from .feature_spec import PAIR_FEATURES

#: pair statuses over which the pose holds still: no image motion, so nothing to estimate
HELD_STILL = (PairStatus.NO_MOTION,)
#: pair statuses whose step is the pair's own rotation and no translation: the translation is unobservable
ROTATION_ONLY = (PairStatus.PURE_ROTATION,)
#: their one-hot columns among the model's pair inputs (:data:`models.feature_spec.PAIR_FEATURES`)
_HELD_STILL_COLUMNS = [PAIR_FEATURES.index(f"status_{s.value}") for s in HELD_STILL]
_ROTATION_ONLY_COLUMNS = [PAIR_FEATURES.index(f"status_{s.value}") for s in ROTATION_ONLY]
#: the pair inputs holding the pair's rotation vector (rad) and whether it is valid
_ROTATION_COLUMNS = [PAIR_FEATURES.index(c) for c in ("e_rx", "e_ry", "e_rz")]
_ROT_VALID_COLUMN = PAIR_FEATURES.index("rot_valid")


def held_still(pairs: np.ndarray) -> np.ndarray:
    """(P, Fp) pair inputs (the model's, as :func:`models.sentences.pair_features` makes them) →
    (P,) bool: True where the pair's status is one of :data:`HELD_STILL`. (Fp,) → a 0-d array."""
    pairs = np.asarray(pairs)
    return np.asarray((pairs[..., _HELD_STILL_COLUMNS] > 0.5).any(axis=-1))


def rotation_only(pairs: np.ndarray) -> np.ndarray:
    """(P, Fp) pair inputs → (P,) bool: True where the pair's status is one of :data:`ROTATION_ONLY`
    (translation unobservable). (Fp,) → a 0-d array."""
    pairs = np.asarray(pairs)
    return np.asarray((pairs[..., _ROTATION_ONLY_COLUMNS] > 0.5).any(axis=-1))


def trajectory_steps(
    motion: np.ndarray, pairs: np.ndarray, model: str | os.PathLike | None = None, first_pair: int = 0
) -> np.ndarray:
    """The model's ``motion`` (P, 6) — or (6,) for one pair — in metres and radians, for the
    pairs whose inputs are ``pairs`` (P, Fp) or (Fp,) → the steps the trajectory composes: a
    copy, zero over the pairs :func:`held_still` marks, and over the pairs :func:`rotation_only`
    marks zero translation with the pair's own rotation (its inputs' ``e_r``; zero if it has none).

    InputError naming ``model`` (and the pair, numbered from ``first_pair``) when a motion is NaN
    or infinite: the inputs are finite and the camera height is range-checked, so only the model
    (damaged or diverged weights) can produce one, and a NaN step would make every later pose NaN.
    """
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
