"""A plain folder of images, with intrinsics given and optional poses and timestamps."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pairvo.core.errors import InputError
from pairvo.core.limits import check_fps
from pairvo.core.trajectory_io import TrajectoryFormat, parse_format, read_kitti_poses, read_timestamps, read_tum

from .base import CameraIntrinsics, ImageListReader
from .common import IntrinsicsLike, check_increasing, intrinsics_source, list_images, sized_intrinsics

NEEDS_INTRINSICS = (
    "an image folder needs camera intrinsics: pass --calib FILE or --fx --fy --cx --cy, "
    "or put a calib.txt beside the images"
)


class ImageFolderReader(ImageListReader):
    """Images (png/jpg/jpeg/bmp/tif) directly in ``path``, in natural name order.

    ``intrinsics``: CameraIntrinsics or a calibration file (KITTI ``calib.txt`` with P0, 9-number
    K, or ``fx fy cx cy``; the size then comes from the first image). ``poses``: a file in
    ``pose_format`` (``"kitti"`` or ``"tum"``) with exactly one row per image, in image order.
    Timestamps come from ``times`` (one per image), else from a TUM poses file, else ``i / fps``.
    """

    kind = "folder"

    def __init__(
        self,
        path: str | os.PathLike,
        intrinsics: IntrinsicsLike | None,
        poses: str | os.PathLike | None = None,
        times: str | os.PathLike | None = None,
        fps: float = 10.0,
        pose_format: TrajectoryFormat | str = "kitti",
    ):
        path = Path(path)
        if not path.is_dir():
            raise InputError(path, "image folder does not exist")
        super().__init__(path, path.resolve().name)
        if intrinsics is None:
            raise InputError(path, NEEDS_INTRINSICS)
        self._images = list_images(path)
        n = len(self._images)
        self._intrinsics_src = intrinsics_source(intrinsics)
        self._intrinsics: CameraIntrinsics | None = None
        self._extra_inputs = [Path(f) for f in (poses, times) if f is not None]
        if not isinstance(intrinsics, CameraIntrinsics):
            self._extra_inputs.append(Path(intrinsics))

        self._timestamps = np.arange(n) / check_fps(fps, path)
        self._poses = None
        if poses is not None:
            fmt = parse_format(pose_format)
            if fmt is TrajectoryFormat.TUM:
                traj = read_tum(poses)
                assert traj.timestamps is not None  # read_tum always gives the timestamps
                self._poses, self._timestamps = traj.poses, traj.timestamps
            else:
                self._poses = read_kitti_poses(poses)
            if len(self._poses) != n:
                raise InputError(poses, f"poses file {Path(poses).name} has {len(self._poses)} poses for {n} images")
        if times is not None:
            self._timestamps = read_timestamps(times)
            if len(self._timestamps) != n:
                raise InputError(
                    times, f"times file {Path(times).name} has {len(self._timestamps)} timestamps for {n} images"
                )
            check_increasing(self._timestamps, Path(times))

    @property
    def intrinsics(self) -> CameraIntrinsics:
        if self._intrinsics is None:
            self._intrinsics = sized_intrinsics(self._intrinsics_src, self._images[0])
        return self._intrinsics

    def input_files(self) -> list[Path | None]:
        return [*super().input_files(), *self._extra_inputs]
