"""From the model's motions to the trajectory's steps: the one rule both paths apply.

The network outputs a motion for every pair, whatever its inputs. Over a pair whose status is
``no_motion`` (:mod:`features.psc_ransac`: the median flow is below ``min_flow_px``, the two frames
are the same picture) there is nothing to estimate: the output there is the model's learned prior
(the speed it saw most in training), not evidence, and composing it moves a camera that stands
still (a frozen feed, a stop at the lights) by metres. So the pose holds still over those pairs:
their step is exactly zero, translation and rotation. The LSTM still steps over them, carrying
its state, so the pairs after a stop are estimated as before.

Streaming (:class:`models.session.VOSession`, torch and onnx alike) and offline
(``evaluate``, the scenario report) both turn motions into steps with :func:`trajectory_steps`,
so their trajectories agree. It also refuses a non-finite motion, so no NaN pose is ever written.
Statuses that may join :data:`HELD_STILL` later (other unobservable steps) only need adding there.
"""

from __future__ import annotations

import os

import numpy as np

from core.errors import InputError
from features.schema import PairStatus

from .feature_spec import PAIR_FEATURES

#: pair statuses over which the pose holds still: no image motion, so nothing to estimate
HELD_STILL = (PairStatus.NO_MOTION,)
#: their one-hot columns among the model's pair inputs (:data:`models.feature_spec.PAIR_FEATURES`)
_HELD_STILL_COLUMNS = [PAIR_FEATURES.index(f"status_{s.value}") for s in HELD_STILL]


def held_still(pairs: np.ndarray) -> np.ndarray:
    """(P, Fp) pair inputs (the model's, as :func:`models.sentences.pair_features` makes them) →
    (P,) bool: True where the pair's status is one of :data:`HELD_STILL`. (Fp,) → a 0-d array."""
    pairs = np.asarray(pairs)
    return np.asarray((pairs[..., _HELD_STILL_COLUMNS] > 0.5).any(axis=-1))


def trajectory_steps(
    motion: np.ndarray, pairs: np.ndarray, model: str | os.PathLike | None = None, first_pair: int = 0
) -> np.ndarray:
    """The model's ``motion`` (P, 6) — or (6,) for one pair — in metres and radians, for the
    pairs whose inputs are ``pairs`` (P, Fp) or (Fp,) → the steps the trajectory composes: a
    copy, zero over the pairs :func:`held_still` marks.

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
    steps[held_still(pairs)] = 0.0
    return steps
