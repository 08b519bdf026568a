"""The physical and practical ranges pairvo accepts for the numbers a user gives it, in one place.

Every boundary that takes one of these numbers (a command-line option, a config file, a library
call, a source's own record) checks it here, so a typo such as ``--camera-height 1e308`` is
refused with the same line wherever it enters, instead of turning into NaN poses downstream.

- the camera height above the road (:func:`check_camera_height`; :func:`choose_camera_height`
  picks the height a run uses: the caller's, else the source's own, else KITTI's);
- the principal point, which lies on the image, and the focal lengths, which give a field of view a
  pinhole camera can have (:func:`check_principal_point`, :func:`check_camera_matrix`);
- a frame rate (:func:`check_fps`);
- how far frames may be upscaled (:data:`MAX_SCALE`) and the smallest frame side (:data:`MIN_FRAME_SIDE`);
- how many threads one job may ask for (:func:`max_threads`).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from typing import Any

from .config import Range
from .constants import DEFAULT_CAMERA_HEIGHT_M
from .errors import InputError

logger = logging.getLogger("pairvo")

#: the camera heights (m) pairvo accepts: a toy robot's camera a few centimetres above the floor up
#: to a mast or a low drone; outside, the value is a typo or a unit slip (mm, km), and the model,
#: which measures every step in camera heights, would turn it into a meaningless (or NaN) trajectory
MIN_CAMERA_HEIGHT_M, MAX_CAMERA_HEIGHT_M = 0.05, 50.0
#: the camera height range as the help texts print it
CAMERA_HEIGHT_RANGE = f"{MIN_CAMERA_HEIGHT_M:g}–{MAX_CAMERA_HEIGHT_M:g} m"
#: the camera heights as a config field declares them (``Annotated[float, CAMERA_HEIGHT]``), worded
#: as :func:`check_camera_height` words them
CAMERA_HEIGHT = Range(
    ge=MIN_CAMERA_HEIGHT_M,
    le=MAX_CAMERA_HEIGHT_M,
    unit="m above the road",
    why=f"KITTI's car: {DEFAULT_CAMERA_HEIGHT_M} m",
)

#: the largest resize factor, chosen (``--scale``) or automatic: beyond 4x an upscale adds no
#: detail and multiplies the work
MAX_SCALE = 4.0
#: the shorter side a frame must keep after resizing for features to be found at all
MIN_FRAME_SIDE = 32

#: the horizontal and vertical fields of view (degrees) a pinhole calibration may give: a focal
#: length outside (from 115x the image side down to 0.044x) is in other units (mm, metres) or a typo,
#: and every pair's geometry fails on it without a word
MIN_FOV_DEG, MAX_FOV_DEG = 0.5, 170.0
#: the frame rates (frames/s) pairvo accepts: one frame per 100 s (a time-lapse) up to a high-speed
#: camera; outside, the steps' time differences overflow the model's float32 inputs (NaN motion)
MIN_FPS, MAX_FPS = 0.01, 10000.0
FPS_RANGE = f"{MIN_FPS:g}–{MAX_FPS:g} frames/s"
#: the frame rates as a config field declares them (``Annotated[float, FPS]``)
FPS = Range(ge=MIN_FPS, le=MAX_FPS, unit="frames/s")

#: the most frames and sequences one synthesize call renders: more is a typo (1e11 frames asked
#: numpy for 7 TiB), and a longer drive is many sequences
MAX_SYNTH_FRAMES, MAX_SYNTH_SEQUENCES = 100_000, 10_000

#: the most threads a job may ask for, whatever the machine: beyond, OpenMP runs out of memory
#: creating them (``libgomp: Out of memory``) long before they could help
MAX_THREADS = 256


def check_camera_height(value: Any, where: Any = None, what: str = "camera height") -> float:
    """``value`` as a camera height in metres, or InputError naming ``where`` (a file or an
    option; None: the input) when it is not a number in :data:`CAMERA_HEIGHT_RANGE`."""
    try:
        height = float(value)
    except (TypeError, ValueError):
        raise InputError(where, f"{what} must be a number of metres, got {value!r}") from None
    if not CAMERA_HEIGHT.admits(height):  # NaN fails too
        raise InputError(where, f"{what} must be {CAMERA_HEIGHT}, got {value!r}")
    return height


@dataclass(frozen=True)
class CameraHeight:
    """The camera height a run uses (``metres``) and where it came from (``origin``): ``option``
    (the caller gave it), ``source`` (the input records it, e.g. a rendered sequence's
    ``scene.json``) or ``default`` (:data:`DEFAULT_CAMERA_HEIGHT_M`, KITTI's car)."""

    metres: float
    origin: str


def choose_camera_height(option: float | None, recorded: float | None, where: Any = None) -> CameraHeight:
    """The camera height for a run: ``option`` (the caller's) when given, else ``recorded`` (the
    source's own), else :data:`DEFAULT_CAMERA_HEIGHT_M`; each checked by :func:`check_camera_height`.

    A source that knows its height must supply it: a rendered sequence at 1.297 m run at the
    default 1.65 m drifts by 27 %. The choice is logged; an ``option`` that differs from the
    ``recorded`` height by more than 1 % is used, with a warning naming both (``where``: the source)."""
    if recorded is not None:
        recorded = check_camera_height(recorded, where, "the source's recorded camera height")
    if option is not None:
        chosen = CameraHeight(check_camera_height(option, "--camera-height"), "option")
        if recorded is not None and abs(chosen.metres / recorded - 1.0) > 0.01:
            logger.warning(
                "camera height %g m (--camera-height) differs from the %g m %s records: the trajectory's "
                "scale follows %g m; drop --camera-height to use the source's",
                chosen.metres,
                recorded,
                where or "the source",
                chosen.metres,
            )
    elif recorded is not None:
        chosen = CameraHeight(recorded, "source")
    else:
        chosen = CameraHeight(DEFAULT_CAMERA_HEIGHT_M, "default")
    logger.info("camera height %g m (%s)", chosen.metres, HEIGHT_ORIGIN_NOTES[chosen.origin])
    return chosen


#: where a camera height came from (:class:`CameraHeight` ``origin``), in words for logs and summaries
HEIGHT_ORIGIN_NOTES = {
    "option": "given by --camera-height",
    "source": "recorded by the source",
    "default": "the default, KITTI's car; pass --camera-height for another mount",
}


def check_principal_point(cx: float, cy: float, width: int, height: int, where: Any = None) -> None:
    """InputError naming ``where`` (the calibration file or the options) unless the principal point
    (``cx``, ``cy``) lies on the ``width``×``height`` image: cx in [0, width], cy in [0, height]. A
    point off the image is a calibration for another resolution, or cx and cy swapped."""
    if not (0.0 <= cx <= width and 0.0 <= cy <= height):
        raise InputError(
            where,
            f"principal point cx={cx:g}, cy={cy:g} is outside the {width}x{height} image: cx must be in "
            f"[0, {width}] and cy in [0, {height}] (a calibration for another resolution, or cx and cy swapped?)",
        )


def check_camera_matrix(fx: float, fy: float, cx: float, cy: float, width: int, height: int, where: Any = None) -> None:
    """InputError naming ``where`` unless the focal lengths give fields of view of
    :data:`MIN_FOV_DEG`–:data:`MAX_FOV_DEG` on the ``width``×``height`` image and the principal
    point lies on it (:func:`check_principal_point`)."""
    for name, focal, side in (("fx", fx, width), ("fy", fy, height)):
        fov = math.degrees(2.0 * math.atan2(side / 2.0, focal)) if focal > 0 else math.nan
        if not MIN_FOV_DEG <= fov <= MAX_FOV_DEG:
            low, high = (side / 2.0 / math.tan(math.radians(f / 2.0)) for f in (MAX_FOV_DEG, MIN_FOV_DEG))
            raise InputError(
                where,
                f"focal length {name}={focal:g} px gives a field of view of {fov:.2f}° over the {side} px image: "
                f"expected {MIN_FOV_DEG:g}–{MAX_FOV_DEG:g}° ({name} {low:.4g}–{high:.4g} px; a calibration in "
                "other units, or for another resolution?)",
            )
    check_principal_point(cx, cy, width, height, where)


def check_fps(value: float, where: Any = None) -> float:
    """``value`` as a frame rate, or InputError naming ``where`` when it is outside :data:`FPS_RANGE`."""
    if not MIN_FPS <= value <= MAX_FPS:  # NaN fails too
        raise InputError(where, f"frame rate must be {FPS_RANGE}, got {value:g}")
    return float(value)


def max_threads() -> int:
    """The most threads a job may use here: four per core, at most :data:`MAX_THREADS`."""
    return max(1, min(MAX_THREADS, 4 * (os.cpu_count() or 1)))
