"""KITTI odometry layout: ``sequences/NN/{image_0/*.png, calib.txt, times.txt}`` + ground truth."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from pairvo.core.constants import KITTI_FRAME_INTERVAL_S
from pairvo.core.errors import InputError
from pairvo.core.trajectory_io import read_kitti_poses, read_timestamps

from .base import CameraIntrinsics, ImageListReader, image_size, require_file
from .common import (
    Calibration,
    IntrinsicsLike,
    check_increasing,
    intrinsics_from_K,
    list_images,
    read_camera_matrix,
)
from .lens import Lens, given_camera

logger = logging.getLogger("pairvo.readers")


class KittiReader(ImageListReader):
    """Left grayscale camera (``image_0``) of a KITTI odometry sequence.

    ``path`` is the sequence folder ``.../sequences/NN``, or the dataset root together with
    ``sequence`` (``"06"`` or ``6``). Ground truth is ``poses.txt`` inside the sequence
    folder if present, else ``<root>/poses/NN.txt``, else none; a ground truth shorter than the
    images is warned about and covers the first frames only (the others' rows of :attr:`poses`
    are NaN and their frames have no pose), since inference does not need it; a longer one is an
    error. ``calib.txt`` holds P0 either
    as a ``P0:`` line or as the first of key-less 12-number rows; a camera handed in as
    ``intrinsics`` (ready intrinsics, a :class:`~pairvo.pipelines.readers.common.Calibration` or a
    calibration file, as ``tum:`` folders take it: a folder in KITTI's layout holding one's own
    images, whose calib.txt is wrong or another camera's) wins over it, and its lens distortion, if
    any, is undone (:class:`~pairvo.pipelines.readers.lens.Lens`). Without ``times.txt`` the
    timestamps are ``i / 10`` s. The image size is read from the first image, once, on first
    use of :attr:`intrinsics`.
    """

    kind = "kitti"

    def __init__(
        self,
        path: str | os.PathLike,
        sequence: str | int | None = None,
        intrinsics: IntrinsicsLike | Calibration | None = None,
        undistort: bool = True,
    ):
        path = Path(path)
        if sequence is not None:
            path = path / "sequences" / (f"{sequence:02d}" if isinstance(sequence, int) else str(sequence))
        if not path.is_dir():
            raise InputError(path, "KITTI sequence folder does not exist")
        super().__init__(path, path.resolve().name)
        image_dir = path / "image_0"
        if not image_dir.is_dir():
            raise InputError(image_dir, "missing image folder image_0/ (left grayscale camera)")
        self._images = list_images(image_dir, (".png",))
        n = len(self._images)
        given = given_camera(intrinsics)
        self._lens = None if given is None else Lens(*given, undistort)
        self._K = (
            read_camera_matrix(require_file(path / "calib.txt", "calibration file calib.txt"), projection_only=True)
            if self._lens is None
            else None
        )
        self._intrinsics: CameraIntrinsics | None = None

        times = path / "times.txt"
        if times.is_file():
            self._timestamps = read_timestamps(times)
            if len(self._timestamps) != n:
                raise InputError(times, f"times.txt has {len(self._timestamps)} timestamps for {n} images")
            check_increasing(self._timestamps, times)
        else:
            self._timestamps = np.arange(n) * KITTI_FRAME_INTERVAL_S  # no times.txt

        self.poses_path = self._find_poses(path)
        self._poses = None
        if self.poses_path is not None:
            self._poses = read_kitti_poses(self.poses_path)
            m = len(self._poses)
            if m > n:
                raise InputError(self.poses_path, f"{self.poses_path.name} has {m} poses for {n} images")
            if m < n:
                logger.warning(
                    "%s: %d poses for %d images: frames %d-%d have no ground truth (only the first %d can be scored)",
                    self.poses_path,
                    m,
                    n,
                    m,
                    n - 1,
                    m,
                )
                self._poses = np.concatenate([self._poses, np.full((n - m, 4, 4), np.nan)])

    @staticmethod
    def _find_poses(seq_dir: Path) -> Path | None:
        resolved = seq_dir.resolve()
        for candidate in (seq_dir / "poses.txt", resolved.parent.parent / "poses" / f"{resolved.name}.txt"):
            if candidate.is_file():
                return candidate
        return None

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """The pinhole camera of the frames :meth:`read_image` gives: calib.txt's P0, or the
        camera handed in (undistorted frames' when it has distortion)."""
        if self._intrinsics is None:
            size = image_size(self._images[0])
            if self._lens is None:
                assert self._K is not None  # read from calib.txt when no camera was handed in
                self._intrinsics = intrinsics_from_K(self._K, *size)
            else:
                self._intrinsics = self._lens.intrinsics(*size)
        return self._intrinsics

    @property
    def intrinsics_from(self) -> str | None:
        """Where the camera handed in came from and what was undone (None: calib.txt, the layout's own)."""
        if self._lens is None:
            return None
        return self._lens.describe(self.intrinsics if self._lens.undistort else None)

    def read_image(self, index: int) -> np.ndarray:
        img = super().read_image(index)
        if self._lens is None or not self._lens.undistort:
            return img
        return self._lens.apply(img, self.intrinsics)  # self.intrinsics builds the maps, once

    def input_files(self) -> list[Path | None]:
        return [
            *super().input_files(),
            self.root / "image_0",
            self.root / "calib.txt",
            self.root / "times.txt",
            self.poses_path,
            None if self._lens is None else self._lens.input_file(),
        ]
