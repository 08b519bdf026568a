"""Sequence readers: every supported source behind one :class:`SequenceReader` interface.

``open_sequence("kitti:/data/sequences/06")`` picks the reader from the ``kind:`` prefix;
:func:`open_input` opens what a user names on the command line (a video, an image folder or
``kind:PATH``, with intrinsics and timestamps from flags), through the same code path.
"""

from __future__ import annotations

import logging
import os
from enum import Enum
from pathlib import Path
from typing import Any

import cv2

from pairvo.core.config import closest
from pairvo.core.constants import KITTI_FRAME_INTERVAL_S
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.inputs import Expect, check_input
from pairvo.core.trajectory_io import read_timestamps

from .airsim import AirSimReader
from .bag import BAG_SUFFIXES, BagReader
from .base import CameraIntrinsics, Frame, ResizedReader, SequenceReader, image_size, read_gray, require_file
from .common import (
    IMAGE_EXTENSIONS,
    Calibration,
    IntrinsicsLike,
    calibration_from_args,
    distortion_values,
    intrinsics_from_args,
    intrinsics_from_K,
    list_images,
    load_intrinsics,
    natural_key,
    read_calibration,
    read_camera_matrix,
)
from .euroc import EurocReader
from .folder import ImageFolderReader
from .kitti import KittiReader
from .synthetic import SyntheticReader
from .tum import TumReader
from .video import CANNOT_OPEN, VideoReader, frame_size, read_speeds

logger = logging.getLogger("pairvo.readers")


class SourceKind(str, Enum):
    """The ``kind`` of ``kind:PATH``. ``synthetic`` is the KITTI layout a renderer writes."""

    KITTI = "kitti"
    TUM = "tum"
    EUROC = "euroc"
    AIRSIM = "airsim"
    VIDEO = "video"
    FOLDER = "folder"
    SYNTHETIC = "synthetic"
    BAG = "bag"


_READERS: dict[SourceKind, type[SequenceReader]] = {
    SourceKind.KITTI: KittiReader,
    SourceKind.TUM: TumReader,
    SourceKind.EUROC: EurocReader,
    SourceKind.AIRSIM: AirSimReader,
    SourceKind.VIDEO: VideoReader,
    SourceKind.FOLDER: ImageFolderReader,
    SourceKind.SYNTHETIC: SyntheticReader,
    SourceKind.BAG: BagReader,
}


#: the kinds, as messages list them
KINDS = ", ".join(k.value for k in SourceKind)


def unknown_kind(kind: str, spec: str) -> InputError:
    """The refusal of ``kind`` in ``spec``: the kinds there are, the closest first."""
    return InputError(
        None,
        f"unknown source kind {kind!r} in {spec!r}{closest(kind, [k.value for k in SourceKind])}; "
        f"expected one of: {KINDS}",
    )


def parse_spec(spec: str) -> tuple[SourceKind, Path]:
    """``"kind:PATH"`` → (kind, path); InputError for an unknown kind, or a path that does not exist
    or is not a file or folder (a FIFO, a device: :func:`pairvo.core.inputs.check_input`)."""
    kind, sep, text = spec.partition(":")
    if not sep or not text:
        raise InputError(None, f"expected KIND:PATH (kind one of: {KINDS}), got {spec!r}")
    try:
        source = SourceKind(kind.strip().lower())
    except ValueError:
        raise unknown_kind(kind, spec) from None
    path = check_input(
        Path(text).expanduser(), Expect.FILE_OR_FOLDER, f"{source.value} source", missing="does not exist"
    )
    return source, path


def _looks_like_kind(text: str) -> str | None:
    """The ``kind`` of a ``kind:PATH``-shaped text whose kind is not one pairvo knows (a word of
    two or more letters before the colon; ``C:`` is a drive), else None."""
    kind, sep, _ = text.partition(":")
    return kind if sep and len(kind) >= 2 and kind.replace("_", "").isalnum() else None


def split_source(source: str | os.PathLike) -> tuple[SourceKind | None, str]:
    """``kind:PATH`` with a known kind → (kind, ``"PATH"``); anything else → (None, the text as it
    is: a bare path). Nothing is checked."""
    text = str(source)
    kind, sep, path = text.partition(":")
    if sep and kind.lower() in {k.value for k in SourceKind}:
        return SourceKind(kind.lower()), path
    return None, text


def _open(kind: SourceKind, path: Path, **kwargs) -> SequenceReader:
    reader = _READERS[kind](path, **kwargs)
    reader.kind = kind.value
    return reader


def open_sequence(spec: str, **kwargs) -> SequenceReader:
    """Open ``kind:PATH`` with the reader for ``kind``; ``kwargs`` go to its constructor.

    >>> open_sequence("video:/x.mp4", intrinsics="calib.txt")  # doctest: +SKIP
    """
    return _open(*parse_spec(spec), **kwargs)


def _beside_or_above(folder: Path, name: str) -> list[Path]:
    """The files ``name`` beside an image folder's images and one level up (KITTI's ``NN/image_0``
    beside ``NN/times.txt`` and ``NN/calib.txt``), nearest first."""
    return [p for p in (folder / name, folder.parent / name) if p.is_file()]


def _find_times(folder: Path, n_images: int) -> Path | None:
    """``times.txt`` beside the images or one level up with one stamp per image, else None."""
    for candidate in _beside_or_above(folder, "times.txt"):
        try:
            if len(read_timestamps(candidate)) == n_images:
                return candidate
        except InputError:
            pass
        logger.warning("ignoring %s: not one timestamp per image", candidate)
    return None


def _is_kitti_sequence(folder: Path) -> bool:
    """A folder in KITTI's sequence layout (``image_0/`` and ``calib.txt``, no images of its own)."""
    return (
        (folder / "image_0").is_dir()
        and (folder / "calib.txt").is_file()
        and not any(p.suffix.lower() in IMAGE_EXTENSIONS for p in folder.iterdir())
    )


def _video_size(path: Path) -> tuple[int, int] | None:
    """(width, height) of a video's frames from its container, or None when OpenCV cannot open it."""
    cap = cv2.VideoCapture(str(path))
    try:
        return frame_size(cap)
    finally:
        cap.release()


#: the kinds that take a camera as a folder does (over their own, which they may lack) but bring their
#: own timestamps: what they bring instead, as the refusal of --times/--fps/--poses says it
_OWN_TIMES = {
    SourceKind.KITTI: "timestamps and ground truth (times.txt, poses.txt)",
    SourceKind.TUM: "timestamps and ground truth (rgb.txt, groundtruth.txt)",
    SourceKind.BAG: "timestamps (the messages' header stamps) and have no ground truth",
}


def _kind_and_path(source: str | os.PathLike) -> tuple[SourceKind, Path]:
    """``kind:PATH`` → its kind and checked path; a bare path → a folder, a ROS bag (by its suffix)
    or else a video. InputError for a path that is not there or a ``kind:`` pairvo does not know."""
    if split_source(source)[0] is not None:
        return parse_spec(str(source))
    path = Path(str(source)).expanduser()
    bogus = _looks_like_kind(str(source))
    if bogus is not None and not os.path.lexists(path):
        raise unknown_kind(bogus, str(source))
    check_input(
        path,
        Expect.FILE_OR_FOLDER,
        "input",
        missing="input does not exist: expected a video file, an image folder or KIND:PATH",
    )
    if path.is_dir():
        if _is_kitti_sequence(path):
            logger.info("%s holds image_0/ and calib.txt: read as kitti:%s", path, path)
            return SourceKind.KITTI, path
        return SourceKind.FOLDER, path
    # no video container ends so
    return (SourceKind.BAG if path.suffix.lower() in BAG_SUFFIXES else SourceKind.VIDEO), path


def open_input(
    source: str | os.PathLike,
    calib: str | os.PathLike | None = None,
    fx: float | None = None,
    fy: float | None = None,
    cx: float | None = None,
    cy: float | None = None,
    dist: Any = None,
    times: str | os.PathLike | None = None,
    fps: float | None = None,
    poses: str | os.PathLike | None = None,
    pose_format: str = "kitti",
    topic: str | None = None,
) -> SequenceReader:
    """``video.mp4`` | ``IMAGE_DIR`` | ``kind:PATH`` → a lazy :class:`SequenceReader`.

    A video or an image folder needs intrinsics: ``calib`` (a calibration file) or all of
    ``fx fy cx cy``; an image folder without them takes a ``calib.txt`` beside or above the
    images (KITTI layout), and a bare folder holding ``image_0/`` and ``calib.txt`` is read as
    ``kitti:``. Image folders take timestamps from ``times``, else from a ``times.txt``
    beside or above the images (KITTI layout), else ``i / fps`` (10 Hz by default), and ground
    truth from ``poses`` (``pose_format`` kitti or tum, one row per image). A ``tum:`` folder
    takes a camera the same way, with lens distortion (``dist`` k1 k2 p1 p2 [k3], or in the
    ``calib`` file), which its reader undoes; without one it has its own (:class:`TumReader`).
    A ``kitti:`` folder (or a bare folder in its layout) takes a camera the same way over its
    ``calib.txt``, and brings its own timestamps and ground truth (``times.txt``, ``poses.txt``).
    A ``bag:`` (a ROS 1 ``.bag``, a ROS 2 ``.db3``/``.mcap`` file or bag folder; a bare path
    with one of these suffixes too) reads the image ``topic`` (needed when it holds more than
    one) with its messages' timestamps; a camera given as for ``tum:`` wins over the topic's
    CameraInfo (:class:`BagReader`). Other kinds bring their own calibration, timestamps and
    ground truth.
    """
    kind, path = _kind_and_path(source)
    if topic is not None and kind is not SourceKind.BAG:
        raise ConfigError(f"--topic is for bag: sources (ROS bags), not {kind.value}: ones; drop it")
    if kind in _OWN_TIMES:
        if times is not None or fps is not None or poses is not None:
            raise ConfigError(f"{kind.value}: sources bring their own {_OWN_TIMES[kind]}; drop --times/--fps/--poses")
        camera = calibration_from_args(calib, fx, fy, cx, cy, dist)
        reader = _open(kind, path, intrinsics=camera, **({"topic": topic} if kind is SourceKind.BAG else {}))
        if camera is not None:
            _ = reader.intrinsics  # the user's camera checked where it enters, as a folder's is
        return reader
    has_intrinsics = calib is not None or any(v is not None for v in (fx, fy, cx, cy, dist))
    if kind not in (SourceKind.FOLDER, SourceKind.VIDEO):
        if has_intrinsics or times is not None or fps is not None or poses is not None:
            raise ConfigError(
                f"{kind.value}: sources bring their own calibration, timestamps and ground truth; "
                "drop --calib/--fx/--fy/--cx/--cy/--dist/--times/--fps/--poses"
            )
        return _open(kind, path)
    intrinsics = None
    if kind is SourceKind.FOLDER and not has_intrinsics:
        found = _beside_or_above(path, "calib.txt")  # what it holds is checked where it is read
        if found:
            calib, has_intrinsics = found[0], True
            logger.info("camera intrinsics from %s", calib)
    if has_intrinsics:
        size = image_size(list_images(path)[0]) if kind is SourceKind.FOLDER else _video_size(path)
        if size is None:
            raise InputError(path, CANNOT_OPEN)
        intrinsics = intrinsics_from_args(calib, fx, fy, cx, cy, dist, width=size[0], height=size[1])
    if kind is SourceKind.VIDEO:
        if times is not None or poses is not None:
            raise ConfigError(
                "--times and --poses are for image folders; a video's timestamps come from its frame rate (--fps)"
            )
        return _open(kind, path, intrinsics=intrinsics, fps=fps, speeds=False)
    if intrinsics is None:
        return _open(kind, path, intrinsics=None)  # raises the "needs intrinsics" error
    if times is None:
        times = _find_times(path, len(list_images(path)))
        if times is not None:
            logger.info("timestamps from %s", times)
    return _open(
        kind,
        path,
        intrinsics=intrinsics,
        times=times,
        fps=1 / KITTI_FRAME_INTERVAL_S if fps is None else fps,
        poses=poses,
        pose_format=pose_format,
    )


__all__ = [
    "AirSimReader",
    "BagReader",
    "Calibration",
    "CameraIntrinsics",
    "EurocReader",
    "Frame",
    "ImageFolderReader",
    "IntrinsicsLike",
    "KittiReader",
    "ResizedReader",
    "SequenceReader",
    "SourceKind",
    "SyntheticReader",
    "TumReader",
    "VideoReader",
    "calibration_from_args",
    "distortion_values",
    "image_size",
    "intrinsics_from_K",
    "intrinsics_from_args",
    "list_images",
    "load_intrinsics",
    "natural_key",
    "open_input",
    "open_sequence",
    "parse_spec",
    "read_calibration",
    "read_camera_matrix",
    "read_gray",
    "read_speeds",
    "require_file",
    "split_source",
]
