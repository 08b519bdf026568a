"""Small parsers the readers share: calibration files, numbered text lines, natural sort."""

from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, overload

import numpy as np

from pairvo.core.errors import InputError
from pairvo.core.inputs import Expect, check_input
from pairvo.core.limits import check_camera_matrix
from pairvo.core.trajectory_io import associate, data_lines, time_order  # noqa: F401  (data_lines, time_order: the readers)

from .base import CameraIntrinsics, image_size

#: What a reader accepts as intrinsics: ready ones, or a calibration file to read.
IntrinsicsLike = CameraIntrinsics | str | os.PathLike

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")

logger = logging.getLogger("pairvo.readers")

_CALIB_FORMS = (
    "a KITTI 'P0:' line (12 numbers), a 3x3 K (9 numbers ending 0 0 1), 'fx fy cx cy' or, for tum: and bag: sources, "
    "'fx fy cx cy k1 k2 p1 p2 [k3]' on one line"
)
#: how many lens distortion coefficients a calibration may give: OpenCV's k1 k2 p1 p2 [k3]
DISTORTION_COUNTS = (4, 5)
#: a distortion a reader cannot undo (every reader but tum:'s reads frames as they are)
_NO_UNDISTORT = (
    "lens distortion (k1 k2 p1 p2 [k3]) is undone for tum: and bag: sources only; give this source a distortion-free "
    "calibration (fx fy cx cy, a 3x3 K or KITTI P0) of undistorted frames"
)


@dataclass(frozen=True)
class Calibration:
    """A camera as a calibration gives it, before its frames are undistorted: ``K`` (3, 3),
    ``distortion`` OpenCV's k1 k2 p1 p2 [k3] ((0,): none) and ``origin``, what gave it (a file,
    the options, factory values) as messages and the run record name it."""

    K: np.ndarray
    origin: str
    distortion: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def distorted(self) -> bool:
        """Whether the frames need undistorting (some coefficient is not zero)."""
        return bool(np.any(self.distortion))


def parse_numbers(path: Path, lineno: int, fields: list[str], what: str) -> np.ndarray:
    """Fields → (len(fields),) float64, or an InputError naming the line and the bad field."""
    out = np.empty(len(fields))
    for k, f in enumerate(fields):
        try:
            out[k] = float(f)
        except ValueError:
            raise InputError(path, f"expected a number, got {f!r} ({what})", line=lineno) from None
    if not np.all(np.isfinite(out)):
        raise InputError(path, f"non-finite value (NaN or inf) in {what}", line=lineno)
    return out


def check_increasing(stamps: np.ndarray, path: Path, lines: np.ndarray | None = None) -> None:
    """Raise unless ``stamps`` (N,) is strictly increasing; ``lines`` (N,) gives line numbers.

    For files whose rows pair one to one with something ordered otherwise (KITTI ``times.txt``
    and image names); files whose rows carry their own timestamp are repaired with
    :func:`~pairvo.core.trajectory_io.time_order` instead."""
    bad = np.nonzero(np.diff(stamps) <= 0)[0]
    if bad.size:
        k = int(bad[0]) + 1
        line = None if lines is None else int(lines[k])
        where = "" if lines is not None else f" (entry {k + 1})"
        raise InputError(
            path,
            f"timestamp {stamps[k].item()!r}{where} is not after the previous one {stamps[k - 1].item()!r}",
            line=line,
        )


def check_unit_quaternions(q: np.ndarray, path: Path, lines: np.ndarray, tol: float = 1e-2) -> None:
    """Raise unless every quaternion of ``q`` (N, 4) has norm 1 within ``tol``."""
    norms = np.linalg.norm(q, axis=1)
    bad = np.nonzero(~(np.abs(norms - 1.0) <= tol))[0]
    if bad.size:
        raise InputError(
            path, f"quaternion norm is {norms[bad[0]]:.4g}, expected a unit quaternion", line=int(lines[bad[0]])
        )


def match_frames(image_stamps: np.ndarray, gt_stamps: np.ndarray, max_diff: float) -> tuple[np.ndarray, np.ndarray]:
    """Nearest ground truth per frame within ``max_diff`` s → (idx_frames, idx_gt), each frame once.

    Both (M,) int, increasing in ``idx_frames``.
    """
    idx_img, idx_gt = associate(image_stamps, gt_stamps, max_diff)
    # When the ground truth is the shorter series, two of its stamps can pick the same frame.
    idx_img, first = np.unique(idx_img, return_index=True)
    return idx_img, idx_gt[first]


def natural_key(name: str) -> list:
    """Sort key that orders ``img2.png`` before ``img10.png``."""
    return [int(p) if p.isdigit() else p.lower() for p in re.split(r"(\d+)", name)]


#: broken image links already warned about in this process
_REPORTED_LINKS: set[str] = set()


def _broken_link(path: Path) -> bool:
    """A symlink whose target is missing (or a loop)."""
    return path.is_symlink() and not path.exists()


def list_images(folder: Path, extensions: tuple[str, ...] = IMAGE_EXTENSIONS) -> list[Path]:
    """Image files directly in ``folder``, naturally sorted; InputError if missing or empty.

    A symlink with an image name whose target is missing stays in the list, with a warning naming
    it: it is a frame of the sequence, and dropping it would shift every later frame's index
    (and its pairing with ``times.txt`` or a poses file). Reading it fails like an unreadable
    image does, so its pairs are flagged ``unreadable_frame``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "image folder does not exist")
    files = sorted(
        (p for p in folder.iterdir() if p.suffix.lower() in extensions and (p.is_file() or _broken_link(p))),
        key=lambda p: natural_key(p.name),
    )
    broken = [p for p in files if _broken_link(p)]
    if broken and len(broken) == len(files):
        raise InputError(folder, f"every image is a symlink to a missing file (first: {broken[0].name})")
    for p in broken:
        if str(p) not in _REPORTED_LINKS:  # a folder is listed more than once per job: say it once
            _REPORTED_LINKS.add(str(p))
            logger.warning("%s: symlink to a missing file (%s): kept as an unreadable frame", p, os.readlink(p))
    if not files:
        raise InputError(folder, f"no images ({', '.join(extensions)}) in folder")
    _refuse_two_images_per_frame(folder, files)
    return files


def _refuse_two_images_per_frame(folder: Path, files: list[Path]) -> None:
    """InputError when two images share a name but for the extension (``000000.png`` and
    ``000000.jpg``): each would be a frame, every pair between them a frozen one, and every later
    frame off its ``times.txt`` row."""
    seen: dict[str, Path] = {}
    for p in files:
        other = seen.setdefault(p.stem, p)
        if other is not p:
            raise InputError(
                folder,
                f"{other.name} and {p.name} are both frame {p.stem}: an image folder holds one image per frame "
                "(keep one format)",
            )


def read_camera_matrix(path: str | os.PathLike, projection_only: bool = False) -> np.ndarray:
    """Read a calibration file → (3, 3) K (see :func:`read_calibration`); ``projection_only``
    accepts only the KITTI forms. A file with lens distortion is refused: only the TUM reader
    undoes it (:func:`read_calibration`)."""
    cal = read_calibration(path, projection_only)
    if cal.distorted:
        raise InputError(cal.origin, _NO_UNDISTORT)
    return cal.K


def read_calibration(path: str | os.PathLike, projection_only: bool = False) -> Calibration:
    """Read a calibration file → :class:`Calibration` (``origin``: the file).

    Accepted: KITTI ``calib.txt`` (``P0: 12 numbers``, or key-less rows of 12 numbers whose first
    row is P0), a 3×3 K as 9 numbers (one line or three), one line ``fx fy cx cy``, or one line
    ``fx fy cx cy k1 k2 p1 p2 [k3]`` (the camera file of TUM-style datasets and DPVO/DROID-SLAM:
    OpenCV's radial-tangential distortion). Nine numbers on one line are a 3×3 K when they end
    ``0 0 1``, else ``fx fy cx cy k1 k2 p1 p2 k3``. ``projection_only`` accepts only the KITTI forms.
    """
    path = check_input(path, Expect.FILE, "calibration file", missing="missing calibration file", inside="calib.txt")
    lines = list(data_lines(path))
    if not lines:
        raise InputError(path, "empty calibration file")
    keyed = [(n, t.split()) for n, t in lines if t.split()[0].endswith(":")]
    if keyed:
        for n, (key, *rest) in keyed:
            if key == "P0:":
                if len(rest) != 12:
                    raise InputError(path, f"expected 12 numbers after 'P0:' (3x4 projection), got {len(rest)}", line=n)
                return _checked(path, n, parse_numbers(path, n, rest, "P0").reshape(3, 4)[:, :3])
        raise InputError(path, "no 'P0:' line (KITTI calibration)")
    for n, text in lines:
        _check_calibration_row(path, n, text)
    first_line, first = lines[0]
    fields = first.replace(",", " ").split()
    if len(fields) == 12:
        P0 = parse_numbers(path, first_line, fields, "P0").reshape(3, 4)
        return _checked(path, first_line, P0[:, :3])
    if projection_only:
        raise InputError(path, f"expected a 3x4 projection P0 (12 numbers), got {len(fields)} numbers", line=first_line)
    one_line = len(lines) == 1
    if one_line and (len(fields) in (4, 8) or (len(fields) == 9 and not _ends_001(fields))):
        what = "fx fy cx cy" if len(fields) == 4 else "fx fy cx cy k1 k2 p1 p2 [k3]"
        fx, fy, cx, cy, *dist = parse_numbers(path, first_line, fields, what)
        return _checked(path, first_line, np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), np.array(dist))
    all_fields = [(n, f) for n, t in lines for f in t.replace(",", " ").split()]
    if len(all_fields) == 9:
        K = np.array([parse_numbers(path, n, [f], "3x3 K")[0] for n, f in all_fields]).reshape(3, 3)
        if not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
            raise InputError(path, "a 3x3 K must have last row 0 0 1 and K[1,0] = 0", line=first_line)
        return _checked(path, first_line, K)
    raise InputError(path, f"expected {_CALIB_FORMS}, got {len(fields)} numbers", line=first_line)


def _ends_001(fields: list[str]) -> bool:
    """Nine numbers ending ``0 0 1``: a 3×3 K's last row (a camera line would need k3 = 1 with
    p1 = p2 = 0 exactly)."""
    return all(_is_number(f) for f in fields[6:]) and [float(f) for f in fields[6:]] == [0.0, 0.0, 1.0]


def _check_calibration_row(path: Path, line: int, text: str) -> None:
    """InputError unless every field of a key-less calibration line is a number (a text header is
    not a row of numbers: counting its words as numbers would mislead)."""
    word = next((f for f in text.replace(",", " ").split() if not _is_number(f)), None)
    if word is not None:
        raise InputError(
            path,
            f"not a calibration row ({word!r} is not a number): expected {_CALIB_FORMS}; "
            "start a header or note with '#'",
            line=line,
        )


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _checked(path: Path, line: int, K: np.ndarray, distortion: np.ndarray | None = None) -> Calibration:
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise InputError(path, f"focal lengths must be positive, got fx={K[0, 0]:g} fy={K[1, 1]:g}", line=line)
    return Calibration(K, str(path), np.zeros(0) if distortion is None else distortion)


def distortion_values(values: Any, where: Any, line: int | None = None) -> np.ndarray:
    """``values`` (numbers, or their text ``"k1,k2,p1,p2[,k3]"``) as OpenCV distortion
    coefficients (4,) or (5,); InputError naming ``where`` (and ``line``) for another count, a
    word or a non-finite value."""
    items = values.replace(",", " ").split() if isinstance(values, str) else values
    try:
        dist = np.array([float(v) for v in items], dtype=np.float64)
        ok = all(not isinstance(v, bool) for v in items)
    except (TypeError, ValueError):
        dist, ok = np.zeros(0), False
    if not ok or dist.size not in DISTORTION_COUNTS or not np.all(np.isfinite(dist)):
        raise InputError(
            None if where is None else str(where),
            f"expected 4 or 5 finite distortion coefficients k1,k2,p1,p2[,k3], got {values!r}",
            line=line,
        )
    return dist


def intrinsics_from_K(K: np.ndarray, width: int, height: int) -> CameraIntrinsics:
    """(3, 3) K plus image size → :class:`CameraIntrinsics` (skew is dropped)."""
    return CameraIntrinsics(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height))


def sized_intrinsics(src: CameraIntrinsics | np.ndarray, first_image: Path) -> CameraIntrinsics:
    """Ready intrinsics as they are; a (3, 3) K gets the size of ``first_image`` (one decode)."""
    return src if isinstance(src, CameraIntrinsics) else intrinsics_from_K(src, *image_size(first_image))


def load_intrinsics(path: str | os.PathLike, width: int, height: int) -> CameraIntrinsics:
    """Read a calibration file (see :func:`read_camera_matrix`) for images of ``width``×``height``."""
    return intrinsics_from_K(read_camera_matrix(path), width, height)


@overload
def intrinsics_source(spec: None) -> None: ...
@overload
def intrinsics_source(spec: CameraIntrinsics) -> CameraIntrinsics: ...
@overload
def intrinsics_source(spec: str | os.PathLike) -> np.ndarray: ...
@overload
def intrinsics_source(spec: IntrinsicsLike) -> CameraIntrinsics | np.ndarray: ...
def intrinsics_source(spec: IntrinsicsLike | None) -> CameraIntrinsics | np.ndarray | None:
    """Ready intrinsics as they are; a calibration path read now → (3, 3) K (size comes later)."""
    if spec is None or isinstance(spec, CameraIntrinsics):
        return spec
    return read_camera_matrix(spec)


def calibration_from_args(
    calib: str | os.PathLike | None = None,
    fx: float | None = None,
    fy: float | None = None,
    cx: float | None = None,
    cy: float | None = None,
    dist: Any = None,
) -> Calibration | None:
    """A camera from command-line style arguments: the ``calib`` file (:func:`read_calibration`),
    or all of fx fy cx cy with the optional distortion ``dist`` (k1 k2 p1 p2 [k3]:
    :func:`distortion_values`). None when nothing is given (the reader may have defaults); a
    partial or conflicting set is an InputError. The image size comes later, from the reader."""
    values = {"fx": fx, "fy": fy, "cx": cx, "cy": cy}
    given = [k for k, v in values.items() if v is not None]
    if calib is not None:
        if given or dist is not None:
            options = " --".join([*given, *(["dist"] if dist is not None else [])])
            raise InputError(
                None,
                f"give either --calib or --fx --fy --cx --cy [--dist], not both (got --calib and --{options}); "
                "a --calib file gives its distortion as 'fx fy cx cy k1 k2 p1 p2 [k3]'",
            )
        return read_calibration(calib)
    if not given:
        if dist is not None:
            raise InputError(None, "--dist goes with the camera matrix: also pass --fx --fy --cx --cy")
        return None
    if len(given) < 4:
        missing = " ".join(f"--{k}" for k, v in values.items() if v is None)
        raise InputError(None, f"incomplete intrinsics: also pass {missing}")
    assert fx is not None and fy is not None and cx is not None and cy is not None  # all four given (above)
    K = np.array([[float(fx), 0.0, float(cx)], [0.0, float(fy), float(cy)], [0.0, 0.0, 1.0]])
    origin = "--fx/--fy/--cx/--cy" + ("/--dist" if dist is not None else "")
    distortion = np.zeros(0) if dist is None else distortion_values(dist, "--dist")
    return Calibration(K, origin, distortion)


def sized_calibration(cal: Calibration, width: int, height: int) -> CameraIntrinsics:
    """``cal``'s camera matrix on a ``width``×``height`` image, checked there
    (:func:`checked_intrinsics`, naming ``cal.origin``)."""
    try:
        K = intrinsics_from_K(cal.K, width, height)
    except ValueError as exc:
        raise InputError(cal.origin, str(exc)) from None
    return checked_intrinsics(K, cal.origin)


def intrinsics_from_args(
    calib: str | os.PathLike | None = None,
    fx: float | None = None,
    fy: float | None = None,
    cx: float | None = None,
    cy: float | None = None,
    dist: Any = None,
    *,
    width: int,
    height: int,
) -> CameraIntrinsics | None:
    """Intrinsics from command-line style arguments (:func:`calibration_from_args`) for a
    source that reads its frames as they are (a video, an image folder): a distortion is refused.

    Returns None when nothing is given (the reader may have defaults); a partial or
    conflicting set is an InputError.
    """
    cal = calibration_from_args(calib, fx, fy, cx, cy, dist)
    if cal is None:
        return None
    if cal.distorted:
        raise InputError(cal.origin, _NO_UNDISTORT)
    return sized_calibration(cal, width, height)


def checked_intrinsics(K: CameraIntrinsics, where: Any) -> CameraIntrinsics:
    """``K`` when it is a camera matrix of its image (:func:`pairvo.core.limits.check_camera_matrix`:
    principal point on the image, a plausible field of view), else InputError naming ``where``
    (the file or options that gave it): checked where the user's intrinsics enter, for every command."""
    check_camera_matrix(K.fx, K.fy, K.cx, K.cy, K.width, K.height, where)
    return K
