"""The options that say how to read a video or an image folder (intrinsics, timestamps, ground
truth), give a ``tum:`` folder or a ``bag:`` its camera (over its own) or pick a bag's image topic,
shared by the commands that read one: ``vo-infer --input`` and ``extract-features --source``. Their values go to
:func:`pairvo.pipelines.readers.open_input` as they are."""

from __future__ import annotations

import argparse
from typing import Any

from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M
from pairvo.core.errors import InputError
from pairvo.core.limits import CAMERA_HEIGHT_RANGE, FPS_RANGE
from pairvo.core.trajectory_io import TrajectoryFormat
from pairvo.pipelines.common import guards
from pairvo.pipelines.readers.common import distortion_values

#: the open_input arguments these options fill (the intrinsics: what a tum: folder takes too)
INTRINSICS_KEYS = ("calib", "fx", "fy", "cx", "cy", "dist")
#: what a bag: source takes: a camera (over its CameraInfo) and the image topic
BAG_KEYS = (*INTRINSICS_KEYS, "topic")
READ_KEYS = (*INTRINSICS_KEYS, "times", "fps", "topic")
#: the options only an image folder takes (a video's timestamps come from its frame rate)
FOLDER_ONLY = ("times", "poses", "pose_format")


def add_input_options(parser: argparse.ArgumentParser, poses: bool = False, applies_to: str = "") -> None:
    """``--calib | --fx --fy --cx --cy``, ``--times``, ``--fps``, ``--topic`` (and with ``poses``:
    ``--poses``, ``--pose-format``) on ``parser``; ``applies_to`` says which inputs they are for."""
    g = parser.add_argument_group(
        f"reading a video, an image folder, a ROS bag, or a kitti:, tum: folder's or bag's camera{applies_to}"
    )
    g.add_argument(
        "--calib",
        help="calibration file (KITTI calib.txt with P0, a 3x3 K, or 'fx fy cx cy'; for kitti:, tum: and bag: "
        "sources, over their own, also 'fx fy cx cy k1 k2 p1 p2 [k3]', whose distortion is undone; an image "
        "folder without one takes a calib.txt beside or above its images)",
    )
    for k in ("fx", "fy", "cx", "cy"):
        g.add_argument(
            f"--{k}",
            type=guards.positive_float if k in ("fx", "fy") else guards.finite_float,
            help="intrinsics in pixels (all four, instead of --calib; kitti:, tum: and bag: sources too, "
            "over their own)",
        )
    g.add_argument(
        "--dist",
        type=distortion,
        metavar="K1,K2,P1,P2[,K3]",
        help="kitti:, tum: and bag: sources: lens distortion of --fx --fy --cx --cy (OpenCV's model), undone "
        "before the frames are used (default: none; a freiburg1/2 folder's own camera has the factory distortion)",
    )
    g.add_argument(
        "--times",
        help="image folder: one timestamp (s) per image (default: a times.txt beside or above the images, else i/fps)",
    )
    g.add_argument(
        "--fps",
        type=guards.fps,
        help=f"frame rate when there are no timestamps, {FPS_RANGE} (folder default 10; video: the container's)",
    )
    g.add_argument(
        "--topic",
        help="bag: the sensor_msgs/Image or CompressedImage topic to read (needed when the bag holds more than "
        "one); its camera comes from the CameraInfo beside it (/cam/image_raw: /cam/camera_info) unless "
        "--calib or --fx --fy --cx --cy [--dist] give one",
    )
    if poses:
        g.add_argument("--poses", help="image folder: ground-truth poses, one per image, in image order")
        g.add_argument(
            "--pose-format",
            choices=[f.value for f in TrajectoryFormat],
            default=TrajectoryFormat.KITTI.value,
            help="format of --poses (default %(default)s; tum rows also give the timestamps)",
        )


def distortion(text: str) -> tuple[float, ...]:
    """argparse type: ``k1,k2,p1,p2[,k3]``, four or five finite numbers."""
    try:
        return tuple(float(v) for v in distortion_values(text, None))
    except InputError as exc:
        raise argparse.ArgumentTypeError(exc.what) from None


distortion.__name__ = "distortion coefficients"


def input_options(args: argparse.Namespace) -> dict[str, Any]:
    """The given options of :func:`add_input_options` as :func:`~pairvo.pipelines.readers.open_input`
    keyword arguments (options not given are left out; so is ``pose_format`` without ``poses``)."""
    out = {k: getattr(args, k) for k in (*READ_KEYS, "poses") if getattr(args, k, None) is not None}
    if "poses" in out:
        out["pose_format"] = args.pose_format
    return out


def add_camera_height_option(parser: argparse.ArgumentParser, which: str) -> None:
    """``--camera-height M`` on ``parser``: metres above the road, checked against
    :data:`~pairvo.core.limits.CAMERA_HEIGHT_RANGE`, default None (the caller's rule); ``which`` says
    which sequences it is for and what they get without it."""
    parser.add_argument(
        "--camera-height",
        dest="camera_height_m",
        type=guards.camera_height_m,
        default=None,
        metavar="M",
        help=f"camera height above the road in metres, {CAMERA_HEIGHT_RANGE}, {which}; the model measures "
        "steps in camera heights, so this sets the metres",
    )


#: what a sequence without a recorded camera height gets, as the help texts say it
HEIGHT_DEFAULT_HELP = f"{DEFAULT_CAMERA_HEIGHT_M} m, KITTI's car"
