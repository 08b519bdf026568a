"""The lens of a source that brings its own calibration with distortion (``tum:`` folders, ``bag:``
CameraInfo), or that a user's camera overrides (``kitti:`` folders): the camera checked on the image
as given, the frames undistorted onto a distortion-free camera, and what the run record says of it.
One piece of code for every reader that undoes distortion.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pairvo.core.errors import InputError
from pairvo.core.limits import check_camera_matrix

from .base import CameraIntrinsics
from .common import Calibration, IntrinsicsLike, intrinsics_from_K, read_calibration, sized_calibration


def given_camera(given: IntrinsicsLike | Calibration | None) -> tuple[CameraIntrinsics | Calibration, bool] | None:
    """The camera handed to a reader (ready intrinsics, a :class:`Calibration`, or a calibration
    file read here) and whether :class:`Lens` checks it on the image (all but ready intrinsics,
    which the caller built for it); None when none was given (the source's own camera then)."""
    if given is None:
        return None
    if isinstance(given, CameraIntrinsics):
        return given, False
    if isinstance(given, Calibration):
        return given, True
    return read_calibration(given), True


class Lens:
    """``camera`` (intrinsics taken as they are, or a :class:`Calibration` that may carry
    distortion), checked against the image when ``check``; its distortion undone when ``undistort``
    (and it has some). :meth:`intrinsics` gives the camera the frames are seen by (building the
    undistortion maps once), :meth:`apply` undistorts a frame, :meth:`describe` says what was done."""

    def __init__(self, camera: CameraIntrinsics | Calibration, check: bool, undistort: bool) -> None:
        self.camera = camera
        self.check = check
        self.undistort = undistort and isinstance(camera, Calibration) and camera.distorted
        self._maps: tuple[np.ndarray, np.ndarray] | None = None

    def intrinsics(self, width: int, height: int) -> CameraIntrinsics:
        """The camera of the ``width``×``height`` frames as the reader delivers them (after undistortion)."""
        cam = self.camera
        if isinstance(cam, CameraIntrinsics):
            return cam
        # a camera is checked on the image as given, before undistortion moves it
        raw = sized_calibration(cam, width, height) if self.check else intrinsics_from_K(cam.K, width, height)
        if not self.undistort:
            return raw
        check_unfolded(cam, width, height)
        size = (width, height)
        new_K = cv2.getOptimalNewCameraMatrix(cam.K, cam.distortion, size, 0.0, size)[0]
        try:
            undistorted = intrinsics_from_K(new_K, width, height)
        except ValueError:  # NaN or a focal length <= 0: coefficients no lens has
            what = f"lens distortion {coefficients(cam)} cannot be undone on this image"
            raise InputError(cam.origin, what) from None
        if self.check:
            where = f"{cam.origin} (after undoing lens distortion {coefficients(cam)})"
            check_camera_matrix(undistorted.fx, undistorted.fy, undistorted.cx, undistorted.cy, width, height, where)
        self._maps = cv2.initUndistortRectifyMap(cam.K, cam.distortion, None, new_K, size, cv2.CV_16SC2)
        return undistorted

    def apply(self, img: np.ndarray, K: CameraIntrinsics) -> np.ndarray:
        """(H, W) ``img`` undistorted onto ``K`` (:meth:`intrinsics`' result); as it is without
        distortion to undo, or when it has another size than the first frame (refused later)."""
        if not self.undistort or img.shape != (K.height, K.width):
            return img
        assert self._maps is not None  # built with the intrinsics
        return cv2.remap(img, *self._maps, cv2.INTER_LINEAR)

    def input_file(self) -> Path | None:
        """The calibration file the camera was read from (an input: no output may overwrite it), else None."""
        cam = self.camera
        if not isinstance(cam, Calibration):
            return None
        try:  # an origin that is no file (the options, factory values) may be any text
            return Path(cam.origin) if Path(cam.origin).is_file() else None
        except (OSError, ValueError):
            return None

    def describe(self, K: CameraIntrinsics | None) -> str:
        """Where the camera came from and what was undone (onto ``K``), as the run record says it."""
        cam = self.camera
        if isinstance(cam, CameraIntrinsics):
            return "intrinsics handed to the reader"
        if not cam.distorted:
            return f"{cam.origin}; no lens distortion"
        if not self.undistort or K is None:
            return f"{cam.origin}; lens distortion {coefficients(cam)} left in the frames"
        return (
            f"{cam.origin}; lens distortion {coefficients(cam)} undone: frames undistorted onto "
            f"fx {K.fx:.1f} fy {K.fy:.1f} cx {K.cx:.1f} cy {K.cy:.1f}"
        )


def coefficients(cam: Calibration) -> str:
    """``k1 k2 p1 p2 [k3] = ...`` as messages and the run record write them."""
    names = "k1 k2 p1 p2 k3".split()[: cam.distortion.size]
    return f"{' '.join(names)} = {' '.join(f'{v:g}' for v in cam.distortion)}"


def check_unfolded(cam: Calibration, width: int, height: int) -> None:
    """InputError naming ``cam.origin`` when its radial distortion folds the frame: the distorted
    radius ``r (1 + k1 r² + k2 r⁴ + k3 r⁶)`` stops growing before it reaches the nearest edge of
    the ``width``×``height`` image (coefficients of another model, or a sign lost). Near the
    corners a fitted polynomial may turn over and is left alone."""
    k1, k2, k3 = cam.distortion[0], cam.distortion[1], (*cam.distortion, 0.0)[4]
    (fx, _, cx), (_, fy, cy) = cam.K[0], cam.K[1]
    edge = min(cx / fx, (width - cx) / fx, cy / fy, (height - cy) / fy)  # normalized, distorted
    r = np.linspace(0.0, 10.0 * max(edge, 1e-6), 20001)
    r2 = r * r
    with np.errstate(over="ignore", invalid="ignore"):  # absurd coefficients: the camera check refuses them
        grown = np.maximum.accumulate(r * (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3))
    turn = np.flatnonzero(np.diff(grown) <= 0)
    peak = grown[turn[0]] if turn.size else grown[-1]
    if peak < edge:
        raise InputError(
            cam.origin,
            f"lens distortion {coefficients(cam)} folds the image: the distorted radius stops growing at "
            f"{peak:.3g} (normalized), inside the frame (edge at {edge:.3g}); coefficients of another camera "
            "model, or a sign lost?",
        )
