"""Video files (anything ``cv2.VideoCapture`` decodes), optionally with comma.ai speed labels."""

from __future__ import annotations

import functools
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pairvo.core.errors import FrameReadError, InputError
from pairvo.core.limits import check_fps

from .base import CameraIntrinsics, SequenceReader
from .common import IntrinsicsLike, data_lines, intrinsics_from_K, intrinsics_source, parse_numbers

logger = logging.getLogger("pairvo.readers")

#: Forward gaps up to this many frames are skipped by grabbing; larger ones seek.
MAX_GRAB_GAP = 64

NEEDS_INTRINSICS = "a video needs camera intrinsics: pass --calib FILE or --fx --fy --cx --cy"


#: why a file is not used as a video: OpenCV cannot open it, or opens it with no frame size (a
#: damaged image or an unknown format under an image's name: OpenCV's image-sequence reader)
CANNOT_OPEN = "OpenCV cannot open this video (or it has no frame size)"


def frame_size(cap: cv2.VideoCapture) -> tuple[int, int] | None:
    """(width, height) of an opened capture's frames, or None when it is not open or reports a
    size of zero (later, a 0x0 frame size is no error message but a traceback)."""
    if not cap.isOpened():
        return None
    width, height = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    return (width, height) if width > 0 and height > 0 else None


def read_speeds(path: str | os.PathLike) -> np.ndarray:
    """comma.ai speed-challenge labels: one speed in m/s per line → (N,)."""
    path = Path(path)
    out = []
    for lineno, text in data_lines(path):
        fields = text.split()
        if len(fields) != 1:
            raise InputError(path, f"expected one speed in m/s, got {len(fields)} fields", line=lineno)
        out.append(parse_numbers(path, lineno, fields, "a speed in m/s")[0])
    if not out:
        raise InputError(path, "no speed labels in file")
    return np.array(out)


@dataclass(frozen=True)
class _VideoProbe:
    width: int
    height: int
    container_fps: float
    n_frames: int
    notices: tuple[str, ...]


@functools.lru_cache(maxsize=32)
def _probe_video(path: str, size: int, mtime_ns: int) -> _VideoProbe:
    """Frame size, container frame rate and the frames that really decode (every frame is grabbed:
    containers' counts are estimates, and a truncated file lists frames it no longer has). Kept per
    file version (size, mtime) for the process: extract-features opens a video once per chunk, and
    one pass over it, with one warning, is enough."""
    cap = cv2.VideoCapture(path)
    try:
        found = frame_size(cap)
        if found is None:
            raise InputError(path, CANNOT_OPEN)
        container_fps = cap.get(cv2.CAP_PROP_FPS)
        container_frames = cap.get(cv2.CAP_PROP_FRAME_COUNT)
        n = 0
        while cap.grab():
            n += 1
    finally:
        cap.release()
    if n == 0:
        raise InputError(path, "no decodable frames in video")
    notices: tuple[str, ...] = ()
    expected = int(container_frames) if math.isfinite(container_frames) else 0
    if expected > n:  # a truncated or damaged file: the frames past the damage are gone
        notices = (
            f"{path}: the video ended early: its container lists {expected} frames, only the first {n} "
            f"decode (truncated or damaged file?); the job uses those {n}",
        )
        logger.warning("%s", notices[0])
    return _VideoProbe(found[0], found[1], container_fps, n, notices)


class VideoReader(SequenceReader):
    """Frames of a video file, decoded on demand, as (H, W) uint8 grayscale.

    Construction grabs (without decoding) every frame once, because the container's frame
    count is often wrong; ``len`` is what actually decodes. Timestamps are ``i / fps`` with
    ``fps`` from the container unless given. Sequential :meth:`read_image` calls reuse one
    open capture; only going backwards or jumping more than :data:`MAX_GRAB_GAP` frames seeks.

    ``speeds``: a labels file (one m/s per line, one per frame), ``None``/``True`` to auto-detect
    ``<video_dir>/<video_stem>.txt`` (the comma.ai layout: ``train.mp4`` + ``train.txt``; its
    ``test.mp4`` has no labels), or ``False`` for none.
    """

    kind = "video"

    def __init__(
        self,
        path: str | os.PathLike,
        intrinsics: IntrinsicsLike | None,
        fps: float | None = None,
        speeds: str | os.PathLike | bool | None = None,
    ):
        path = Path(path)
        if not path.is_file():
            raise InputError(path, "video file does not exist")
        super().__init__(path, path.stem)
        if intrinsics is None:
            raise InputError(path, NEEDS_INTRINSICS)
        st = path.stat()
        probe = _probe_video(str(path), st.st_size, st.st_mtime_ns)
        width, height, container_fps, n = probe.width, probe.height, probe.container_fps, probe.n_frames
        self.notices = probe.notices
        if fps is None:
            if not (math.isfinite(container_fps) and container_fps > 0):
                raise InputError(path, "the container gives no frame rate: pass fps")
            fps = container_fps
        self.fps = check_fps(fps, path)
        self._timestamps = np.arange(n) / self.fps

        src = intrinsics_source(intrinsics)
        self._intrinsics = src if isinstance(src, CameraIntrinsics) else intrinsics_from_K(src, width, height)
        if (self._intrinsics.width, self._intrinsics.height) != (width, height):
            raise InputError(
                path,
                f"intrinsics are for {self._intrinsics.width}x{self._intrinsics.height} "
                f"images but the video is {width}x{height}",
            )

        self.speeds_path: Path | None
        if speeds is None or speeds is True:
            auto = path.with_suffix(".txt")
            self.speeds_path = auto if auto.is_file() else None
        elif speeds is False:
            self.speeds_path = None
        else:
            self.speeds_path = Path(speeds)
        self._speeds = None
        if self.speeds_path is not None:
            self._speeds = read_speeds(self.speeds_path)
            if len(self._speeds) != n:
                raise InputError(
                    self.speeds_path,
                    f"{self.speeds_path.name} has {len(self._speeds)} speed labels for {n} video frames",
                )

        self._cap: cv2.VideoCapture | None = None
        self._next = 0  # index the open capture decodes next

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    @property
    def speeds(self) -> np.ndarray | None:
        return self._speeds

    def input_files(self) -> list[Path | None]:
        return [self.root, self.speeds_path]

    def read_image(self, index: int) -> np.ndarray:
        if not 0 <= index < len(self):
            raise IndexError(f"frame {index} out of range for a video of {len(self)} frames")
        try:
            if self._cap is None:
                self._cap = cv2.VideoCapture(str(self.root))
                self._next = 0
                if not self._cap.isOpened():
                    raise FrameReadError(self.root, CANNOT_OPEN)
            gap = index - self._next
            if gap < 0 or gap > MAX_GRAB_GAP:
                self._cap.set(cv2.CAP_PROP_POS_FRAMES, index)
            else:
                for _ in range(gap):
                    if not self._cap.grab():
                        raise FrameReadError(self.root, f"frame {index} cannot be decoded")
            ok, img = self._cap.read()
            if not ok or img is None:
                raise FrameReadError(self.root, f"frame {index} cannot be decoded")
        except BaseException:
            self.close()  # position unknown now: reopen on the next call
            raise
        self._next = index + 1
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img

    def close(self) -> None:
        """Release the open capture (a later :meth:`read_image` reopens it)."""
        cap = getattr(self, "_cap", None)  # None too before __init__ got that far
        if cap is not None:
            cap.release()
            self._cap = None

    def __del__(self):
        self.close()
