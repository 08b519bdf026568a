"""TUM RGB-D (and TUM-style mono) layout: ``rgb.txt``, ``rgb/*.png``, ``groundtruth.txt``."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from core.errors import InputError
from core.trajectory_io import read_tum

from .base import CameraIntrinsics, SequenceReader, read_gray, require_file
from .common import (
    IntrinsicsLike,
    data_lines,
    intrinsics_source,
    match_frames,
    parse_numbers,
    sized_intrinsics,
    time_order,
)

#: Factory calibration of the three TUM RGB-D Kinects (fx, fy, cx, cy), from the dataset page.
TUM_DEFAULT_INTRINSICS: dict[str, tuple[float, float, float, float]] = {
    "freiburg1": (517.3, 516.5, 318.6, 255.3),
    "freiburg2": (520.9, 521.0, 325.1, 249.7),
    "freiburg3": (535.4, 539.2, 320.1, 247.6),
}


class TumReader(SequenceReader):
    """Colour images of a TUM RGB-D sequence, read as grayscale.

    Frames are the rows of ``rgb.txt`` (``timestamp rgb/xxx.png``). Ground truth
    ``groundtruth.txt`` is associated to them by nearest timestamp within ``max_diff`` s.
    When some frames match, **only the matched frames are kept** (the sequence gets shorter;
    :attr:`dropped` counts the others) so every frame has a pose; when none match, all frames
    are kept and :attr:`poses` is None.

    Intrinsics, first found wins: the ``intrinsics`` argument (CameraIntrinsics or a calibration
    file), ``camera.txt`` / ``calib.txt`` in the folder (``fx fy cx cy``, 9-number K or KITTI P0),
    the freiburg1/2/3 factory values picked from the folder name. The image size comes from
    the first image.
    """

    kind = "tum"

    def __init__(self, path: str | os.PathLike, max_diff: float = 0.02, intrinsics: IntrinsicsLike | None = None):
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

        self._intrinsics_src = intrinsics_source(intrinsics) if intrinsics is not None else self._find_intrinsics(path)
        self._intrinsics: CameraIntrinsics | None = None

    @staticmethod
    def _find_intrinsics(path: Path) -> np.ndarray:
        for name in ("camera.txt", "calib.txt"):
            if (path / name).is_file():
                return intrinsics_source(path / name)
        match = re.search(r"freiburg[123]", path.resolve().name)
        if match:
            fx, fy, cx, cy = TUM_DEFAULT_INTRINSICS[match.group(0)]
            return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
        raise InputError(
            path,
            "no intrinsics: add camera.txt ('fx fy cx cy'), name the folder after "
            "freiburg1/2/3, or pass intrinsics= (--calib or --fx --fy --cx --cy)",
        )

    @property
    def intrinsics(self) -> CameraIntrinsics:
        if self._intrinsics is None:
            self._intrinsics = sized_intrinsics(self._intrinsics_src, self._files[0])
        return self._intrinsics

    def read_image(self, index: int) -> np.ndarray:
        return read_gray(self._files[index])

    def frame_name(self, index: int) -> str:
        return str(self._files[index])

    def input_files(self) -> list[Path | None]:
        return [
            self.root,
            *(self.root / n for n in ("rgb.txt", "groundtruth.txt", "camera.txt", "calib.txt")),
            *self._files,
        ]
