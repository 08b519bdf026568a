"""TUM RGB-D (and TUM-style mono) layout: ``rgb.txt``, ``rgb/*.png``, ``groundtruth.txt``."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from pairvo.core.errors import InputError
from pairvo.core.trajectory_io import read_tum

from .base import CameraIntrinsics, SequenceReader, image_size, read_gray, require_file
from .common import (
    Calibration,
    IntrinsicsLike,
    data_lines,
    match_frames,
    parse_numbers,
    read_calibration,
    time_order,
)
from .lens import Lens, given_camera

#: Factory calibration of the three TUM RGB-D Kinects' colour cameras (fx, fy, cx, cy), from the
#: dataset page ("File Formats", intrinsic camera calibration)
TUM_DEFAULT_INTRINSICS: dict[str, tuple[float, float, float, float]] = {
    "freiburg1": (517.3, 516.5, 318.6, 255.3),
    "freiburg2": (520.9, 521.0, 325.1, 249.7),
    "freiburg3": (535.4, 539.2, 320.1, 247.6),
}
#: their lens distortion, OpenCV's k1 k2 p1 p2 k3 (the page's d0..d4; freiburg3's is zero)
TUM_DEFAULT_DISTORTION: dict[str, tuple[float, ...]] = {
    "freiburg1": (0.2624, -0.9531, -0.0054, 0.0026, 1.1633),
    "freiburg2": (0.2312, -0.7849, -0.0033, -0.0001, 0.9172),
    "freiburg3": (0.0, 0.0, 0.0, 0.0, 0.0),
}
#: the options that give a tum: folder its camera, as the "no intrinsics" error names them
CAMERA_OPTIONS = "--calib FILE or --fx --fy --cx --cy [--dist k1,k2,p1,p2[,k3]]"


class TumReader(SequenceReader):
    """Colour images of a TUM RGB-D sequence, read as grayscale.

    Frames are the rows of ``rgb.txt`` (``timestamp rgb/xxx.png``). Ground truth
    ``groundtruth.txt`` is associated to them by nearest timestamp within ``max_diff`` s.
    When some frames match, **only the matched frames are kept** (the sequence gets shorter;
    :attr:`dropped` counts the others) so every frame has a pose; when none match, all frames
    are kept and :attr:`poses` is None.

    The camera, first found wins: the ``intrinsics`` argument (CameraIntrinsics, taken as it
    is; a :class:`~pairvo.pipelines.readers.common.Calibration`; or a calibration file), ``camera.txt`` /
    ``calib.txt`` in the folder (:func:`~pairvo.pipelines.readers.common.read_calibration`: ``fx fy cx
    cy [k1 k2 p1 p2 [k3]]``, a 3x3 K or KITTI P0), the freiburg1/2/3 factory values (with their
    lens distortion) picked from the folder name. A camera handed in (argument) is checked against
    the image (:func:`pairvo.core.limits.check_camera_matrix`, naming where it came from). The image size
    comes from the first image.

    Lens distortion is undone in :meth:`read_image` (``undistort``, default on), so every consumer
    sees pinhole frames: ``cv2.initUndistortRectifyMap`` once per sequence, ``cv2.remap`` per frame,
    onto ``cv2.getOptimalNewCameraMatrix(alpha=0)``, the camera matrix whose every pixel has a
    source pixel (with the same K, 6 % of a freiburg1 frame would be a black fill, whose edge a
    detector finds in the same place in every frame: matches that say "no motion").
    :attr:`intrinsics` are those of the undistorted frames; :attr:`intrinsics_from` says where the
    camera came from and what was undone.
    """

    kind = "tum"

    def __init__(
        self,
        path: str | os.PathLike,
        max_diff: float = 0.02,
        intrinsics: IntrinsicsLike | Calibration | None = None,
        undistort: bool = True,
    ):
        path = Path(path)
        if not path.is_dir():
            raise InputError(path, "TUM sequence folder does not exist")
        super().__init__(path, path.resolve().name)
        rgb_txt = require_file(path / "rgb.txt", "image list rgb.txt")
        stamps, files, lines = [], [], []
        for lineno, text in data_lines(rgb_txt):
            fields = text.split()
            if len(fields) != 2:
                raise InputError(rgb_txt, f"expected 'timestamp filename', got {len(fields)} fields", line=lineno)
            stamps.append(parse_numbers(rgb_txt, lineno, fields[:1], "timestamp in seconds")[0])
            files.append(path / fields[1])
            lines.append(lineno)
        if not stamps:
            raise InputError(rgb_txt, "no images listed")
        order = time_order(np.array(stamps), rgb_txt, np.array(lines))  # sorted, repeats dropped (logged)
        stamps, files = np.array(stamps)[order], [files[i] for i in order]

        self.dropped = 0
        self._poses = None
        gt_path = path / "groundtruth.txt"
        if gt_path.is_file():
            gt = read_tum(gt_path)
            assert gt.timestamps is not None  # read_tum always gives the timestamps
            idx_img, idx_gt = match_frames(stamps, gt.timestamps, max_diff)
            if len(idx_img):
                self.dropped = len(stamps) - len(idx_img)
                stamps, files = stamps[idx_img], [files[i] for i in idx_img]
                self._poses = gt.poses[idx_gt]
        self._timestamps, self._files = stamps, files

        self._lens = Lens(*self._find_camera(path, intrinsics), undistort)
        self._intrinsics: CameraIntrinsics | None = None

    @staticmethod
    def _find_camera(
        path: Path, given: IntrinsicsLike | Calibration | None
    ) -> tuple[CameraIntrinsics | Calibration, bool]:
        """The camera (see the class) and whether to check it against the image (one handed in)."""
        camera = given_camera(given)
        if camera is not None:
            return camera
        for name in ("camera.txt", "calib.txt"):
            if (path / name).is_file():
                return read_calibration(path / name), False
        match = re.search(r"freiburg[123]", path.resolve().name)
        if match:
            fx, fy, cx, cy = TUM_DEFAULT_INTRINSICS[match.group(0)]
            K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
            dist = np.array(TUM_DEFAULT_DISTORTION[match.group(0)])
            origin = f"{match.group(0)} factory calibration (TUM RGB-D, from the folder name)"
            return Calibration(K, origin, dist), False
        raise InputError(
            path,
            f"no intrinsics: pass {CAMERA_OPTIONS} (a job file: the same keys), add camera.txt "
            "('fx fy cx cy [k1 k2 p1 p2 [k3]]') to the folder, or name it after freiburg1/2/3",
        )

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """The pinhole camera of the frames :meth:`read_image` gives (undistorted ones' when
        the calibration has distortion)."""
        if self._intrinsics is None:
            self._intrinsics = self._frame_intrinsics()
        return self._intrinsics

    def _frame_intrinsics(self) -> CameraIntrinsics:
        if isinstance(self._lens.camera, CameraIntrinsics):
            return self._lens.camera
        return self._lens.intrinsics(*image_size(self._files[0]))

    @property
    def intrinsics_from(self) -> str:
        """Where the camera came from and what was undone, as the run record says it."""
        return self._lens.describe(self.intrinsics if self._lens.undistort else None)

    def read_image(self, index: int) -> np.ndarray:
        img = read_gray(self._files[index])
        # self.intrinsics builds the undistortion maps, once per sequence
        return self._lens.apply(img, self.intrinsics) if self._lens.undistort else img

    def frame_name(self, index: int) -> str:
        return str(self._files[index])

    def input_files(self) -> list[Path | None]:
        return [
            self.root,
            *(self.root / n for n in ("rgb.txt", "groundtruth.txt", "camera.txt", "calib.txt")),
            self._lens.input_file(),
            *self._files,
        ]
