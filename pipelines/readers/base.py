"""The one small interface every sequence reader implements.

A reader is lazy: construction reads only the small text files (calibration, timestamps,
poses, file lists); images are decoded one at a time in :meth:`SequenceReader.read_frame`,
so a 5,000-frame sequence never sits in memory.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pairvo.core.errors import FrameReadError, FrameSizeError
from pairvo.core.inputs import Expect, check_input
from pairvo.pipelines.common.guards import check_scaled_size


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the (rectified, undistorted) image, in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self):
        vals = (self.fx, self.fy, self.cx, self.cy)
        if not all(np.isfinite(vals)) or self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"intrinsics need finite fx, fy > 0, got {vals}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")

    @property
    def K(self) -> np.ndarray:
        """(3, 3) camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_projection(cls, P: np.ndarray, width: int, height: int) -> CameraIntrinsics:
        """From a 3×4 projection matrix such as KITTI's ``P0``."""
        P = np.asarray(P, dtype=np.float64).reshape(3, 4)
        return cls(float(P[0, 0]), float(P[1, 1]), float(P[0, 2]), float(P[1, 2]), int(width), int(height))

    def scaled(self, factor: float) -> CameraIntrinsics:
        """Intrinsics of the image resized by ``factor`` (pixel-centre convention)."""
        w, h = round(self.width * factor), round(self.height * factor)
        sx, sy = w / self.width, h / self.height
        return CameraIntrinsics(
            self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5, w, h
        )

    def to_dict(self) -> dict:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": self.width, "height": self.height}


@dataclass
class Frame:
    """One frame of a sequence.

    ``image``: (H, W) uint8 grayscale. ``pose``: (4, 4) camera-to-world ground truth or None.
    ``speed``: ground-truth speed label in m/s where the source has one (comma.ai layout).
    """

    index: int
    timestamp: float
    image: np.ndarray
    pose: np.ndarray | None = None
    speed: float | None = None


class SequenceReader(ABC):
    """Frames in order, with timestamps, optional ground-truth poses and the intrinsics."""

    #: short name of the source kind ("kitti", "tum", ...)
    kind: str = ""

    def __init__(self, root: Path, name: str):
        self.root = Path(root)
        self.name = name

    @property
    @abstractmethod
    def intrinsics(self) -> CameraIntrinsics: ...

    #: what a job's final summary repeats about this input, one line each (a video that ended early)
    notices: tuple[str, ...] = ()

    @property
    def intrinsics_from(self) -> str | None:
        """Where :attr:`intrinsics` came from and what was done to the frames for them (a lens
        distortion undone), as the run record says it; None: the source's own layout says it."""
        return None

    #: set by each reader's constructor: (N,) timestamps and (N, 4, 4) poses or None
    _timestamps: np.ndarray
    _poses: np.ndarray | None = None

    @property
    def timestamps(self) -> np.ndarray:
        """(N,) seconds, strictly increasing."""
        return self._timestamps

    @property
    def poses(self) -> np.ndarray | None:
        """(N, 4, 4) camera-to-world ground truth aligned with the frames, or None."""
        return self._poses

    @property
    def speeds(self) -> np.ndarray | None:
        """(N,) ground-truth speed labels in m/s, or None."""
        return None

    @property
    def camera_height_m(self) -> float | None:
        """The camera's height above the road in metres where the source knows it (rendered
        sequences), else None (real sources do not)."""
        return None

    def __len__(self) -> int:
        return len(self.timestamps)

    @abstractmethod
    def read_image(self, index: int) -> np.ndarray:
        """Decode frame ``index`` as (H, W) uint8; raise :class:`FrameReadError` if it cannot."""

    def frame_name(self, index: int) -> str:
        """What a message about frame ``index`` names: its image file, else the source and the index."""
        return f"{self.root} (frame {index})"

    def read_sized_image(self, index: int) -> np.ndarray:
        """:meth:`read_image`, checked against the sequence's frame size (its first frame's, which
        the intrinsics carry): a frame of another size raises :class:`FrameSizeError` naming it."""
        img = self.read_image(index)
        K = self.intrinsics
        check_frame_size(img, K.width, K.height, self.frame_name(index))
        return img

    def try_read_image(self, index: int) -> tuple[np.ndarray | None, str | None, bool]:
        """:meth:`read_sized_image` that does not raise: ``(image, None, False)``, or ``(None, why,
        wrong_size)`` for a frame that cannot be used (``wrong_size``: it has another size)."""
        try:
            return self.read_sized_image(index), None, False
        except FrameSizeError as exc:
            return None, str(exc), True
        except FrameReadError as exc:
            return None, str(exc), False

    def input_files(self) -> list[Path | None]:
        """The files and folders this source reads (an output must not be one of them; None: an
        optional input this source does not have)."""
        return [self.root]

    def read_frame(self, index: int) -> Frame:
        n = len(self)
        if not 0 <= index < n:
            raise IndexError(f"frame {index} out of range for a sequence of {n} frames")
        poses, speeds = self.poses, self.speeds
        pose = None if poses is None or not np.isfinite(poses[index]).all() else poses[index]  # NaN: no truth
        return Frame(
            index=index,
            timestamp=float(self.timestamps[index]),
            image=self.read_image(index),
            pose=pose,
            speed=None if speeds is None else float(speeds[index]),
        )

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self.read_frame(i)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.root)!r}, frames={len(self)})"


def read_gray(path: Path) -> np.ndarray:
    """Decode an image file as 8-bit grayscale, or raise :class:`FrameReadError` naming it."""
    path = Path(path)
    if not path.is_file():
        raise FrameReadError(
            path, "image is a symlink to a missing file" if path.is_symlink() else "image file is missing"
        )
    data = np.fromfile(path, dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    if img is None:
        raise FrameReadError(path, "image cannot be decoded (unreadable or truncated)")
    if img.dtype != np.uint8:  # 16-bit PNGs
        img = cv2.convertScaleAbs(img, alpha=255.0 / max(int(img.max()), 1))
    return img


def check_frame_size(image: np.ndarray, width: int, height: int, where: str | Path) -> None:
    """Raise :class:`FrameSizeError` naming ``where`` unless ``image`` is ``width``×``height``."""
    h, w = image.shape[:2]
    if (w, h) != (width, height):
        raise FrameSizeError(
            where,
            f"frame is {w}x{h}, the sequence's first frame is {width}x{height}: not used, "
            "its pairs are flagged frame_size_mismatch",
        )


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) of an image file, decoding it once (used only for the first frame)."""
    img = read_gray(path)
    return img.shape[1], img.shape[0]


def require_file(path: Path, what: str) -> Path:
    """``path`` when it is a regular file; InputError "missing WHAT" or saying what it is instead
    (a folder, a FIFO, a device, a symlink loop: :func:`pairvo.core.inputs.check_input`)."""
    return check_input(path, Expect.FILE, what, missing=f"missing {what}")


class ImageListReader(SequenceReader):
    """A reader whose frames are image files listed at construction (``self._images``)."""

    _images: list[Path]

    @property
    def image_paths(self) -> list[Path]:
        return list(self._images)

    def read_image(self, index: int) -> np.ndarray:
        return read_gray(self._images[index])

    def frame_name(self, index: int) -> str:
        return str(self._images[index])

    def input_files(self) -> list[Path | None]:
        return [self.root, *self._images]


class ResizedReader(SequenceReader):
    """Another reader's frames resized by ``scale`` (``cv2.INTER_AREA``), intrinsics to match.

    Models see frames at the resolution they were trained on; this brings any source there.
    """

    def __init__(self, inner: SequenceReader, scale: float):
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be a positive number, got {scale}")
        super().__init__(inner.root, inner.name)
        self.inner, self.scale, self.kind, self.notices = inner, float(scale), inner.kind, inner.notices
        self._scaled: CameraIntrinsics | None = None

    @property
    def intrinsics(self) -> CameraIntrinsics:
        if self._scaled is None:
            K = self.inner.intrinsics
            check_scaled_size(K.width, K.height, self.scale, self.root)
            self._scaled = K.scaled(self.scale)
        return self._scaled

    @property
    def timestamps(self) -> np.ndarray:
        return self.inner.timestamps

    @property
    def poses(self) -> np.ndarray | None:
        return self.inner.poses

    @property
    def speeds(self) -> np.ndarray | None:
        return self.inner.speeds

    @property
    def camera_height_m(self) -> float | None:
        return self.inner.camera_height_m

    @property
    def intrinsics_from(self) -> str | None:
        return self.inner.intrinsics_from

    def read_image(self, index: int) -> np.ndarray:
        """The inner frame resized; one of another size than the first is never stretched to fit:
        :class:`FrameSizeError`, as the inner reader's :meth:`read_sized_image` raises it."""
        K = self.intrinsics
        return cv2.resize(self.inner.read_sized_image(index), (K.width, K.height), interpolation=cv2.INTER_AREA)

    def frame_name(self, index: int) -> str:
        return self.inner.frame_name(index)

    def input_files(self) -> list[Path | None]:
        return self.inner.input_files()

    def close(self) -> None:
        close = getattr(self.inner, "close", None)
        if callable(close):
            close()
