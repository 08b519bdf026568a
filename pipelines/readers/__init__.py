"""Sequence readers: every supported source behind one :class:`SequenceReader` interface.

``open_sequence("kitti:/data/sequences/06")`` picks the reader from the ``kind:`` prefix.
"""
from __future__ import annotations

from enum import Enum
from pathlib import Path

from core.errors import InputError
from .airsim import AirSimReader
from .base import CameraIntrinsics, Frame, ResizedReader, SequenceReader, image_size, read_gray, require_file
from .common import (IntrinsicsLike, intrinsics_from_args, intrinsics_from_K, list_images, load_intrinsics,
                     natural_key, read_camera_matrix)
from .euroc import EurocReader
from .folder import ImageFolderReader
from .kitti import KittiReader
from .synthetic import SyntheticReader
from .tum import TumReader
from .video import VideoReader, read_speeds


class SourceKind(str, Enum):
    """The ``kind`` of ``kind:PATH``. ``synthetic`` is the KITTI layout a renderer writes."""

    KITTI = "kitti"
    TUM = "tum"
    EUROC = "euroc"
    AIRSIM = "airsim"
    VIDEO = "video"
    FOLDER = "folder"
    SYNTHETIC = "synthetic"


_READERS: dict[SourceKind, type[SequenceReader]] = {
    SourceKind.KITTI: KittiReader,
    SourceKind.TUM: TumReader,
    SourceKind.EUROC: EurocReader,
    SourceKind.AIRSIM: AirSimReader,
    SourceKind.VIDEO: VideoReader,
    SourceKind.FOLDER: ImageFolderReader,
    SourceKind.SYNTHETIC: SyntheticReader,
}


def parse_spec(spec: str) -> tuple[SourceKind, Path]:
    """``"kind:PATH"`` → (kind, path); InputError for an unknown kind or a path that does not exist."""
    kinds = ", ".join(k.value for k in SourceKind)
    kind, sep, path = spec.partition(":")
    if not sep or not path:
        raise InputError(None, f"expected KIND:PATH (kind one of: {kinds}), got {spec!r}")
    try:
        source = SourceKind(kind.strip().lower())
    except ValueError:
        raise InputError(None, f"unknown source kind {kind!r} in {spec!r}, expected one of: {kinds}") from None
    path = Path(path).expanduser()
    if not path.exists():
        raise InputError(path, "does not exist")
    return source, path


def open_sequence(spec: str, **kwargs) -> SequenceReader:
    """Open ``kind:PATH`` with the reader for ``kind``; ``kwargs`` go to its constructor.

    >>> open_sequence("video:/x.mp4", intrinsics="calib.txt")  # doctest: +SKIP
    """
    source, path = parse_spec(spec)
    reader = _READERS[source](path, **kwargs)
    reader.kind = source.value
    return reader


__all__ = [
    "AirSimReader", "CameraIntrinsics", "EurocReader", "Frame", "ImageFolderReader", "IntrinsicsLike",
    "KittiReader", "ResizedReader", "SequenceReader", "SourceKind", "SyntheticReader", "TumReader", "VideoReader",
    "image_size",
    "intrinsics_from_K", "intrinsics_from_args", "list_images", "load_intrinsics", "natural_key",
    "open_sequence", "parse_spec", "read_camera_matrix", "read_gray", "read_speeds", "require_file",
]
