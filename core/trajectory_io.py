"""Trajectory files: KITTI (12 numbers per row, 3×4 row-major) and TUM (``t tx ty tz qx qy qz qw``).

Readers validate every row and raise :class:`~pairvo.core.errors.InputError` naming the file,
the line and what was expected. Writers are atomic (temporary file, then rename), so a
reader never sees half a trajectory. Both formats are what evo and the KITTI devkit read.
"""

from __future__ import annotations

import codecs
import logging
import os
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np

from pairvo.core.atomic import atomic_write_text
from pairvo.core.errors import InputError
from pairvo.core.geometry import (
    ORTHONORMAL_TOL,
    QuatOrder,
    make_pose,
    matrix_to_quat,
    orthonormality_error,
    quat_to_matrix,
)
from pairvo.core.inputs import Expect, check_input

logger = logging.getLogger("pairvo.io")


class TrajectoryFormat(str, Enum):
    KITTI = "kitti"
    TUM = "tum"


@dataclass
class Trajectory:
    """Poses (N, 4, 4) camera-to-world, with optional timestamps (N,) in seconds."""

    poses: np.ndarray
    timestamps: np.ndarray | None = None

    def __post_init__(self):
        self.poses = np.asarray(self.poses, dtype=np.float64)
        if self.poses.ndim != 3 or self.poses.shape[1:] != (4, 4):
            raise ValueError(f"poses must be (N, 4, 4), got {self.poses.shape}")
        if self.timestamps is not None:
            self.timestamps = np.asarray(self.timestamps, dtype=np.float64)
            if self.timestamps.shape != (len(self.poses),):
                raise ValueError(f"{len(self.poses)} poses but timestamps of shape {self.timestamps.shape}")

    def __len__(self) -> int:
        return len(self.poses)

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) camera centres in world coordinates."""
        return self.poses[:, :3, 3]

    def subset(self, idx: np.ndarray) -> Trajectory:
        return Trajectory(self.poses[idx], None if self.timestamps is None else self.timestamps[idx])


#: the largest magnitude of a pose's number (positions in metres; rotation entries are at most 1):
#: UTM northings reach 1e7 m and Earth-centred coordinates 6.4e6 m, so anything beyond is a
#: broken row, and its square, which the metrics take, would overflow (1e308 from a bad writer)
MAX_POSE_VALUE = 1e8
#: the largest timestamp (s): 1e12 s is 31,700 years after the epoch; nanosecond clocks (1.7e18)
#: lie beyond it, and TUM and KITTI timestamps are seconds
MAX_TIMESTAMP_S = 1e12


def _numbers(
    path: Path, lineno: int, text: str, expected: int, what: str, limits: tuple[float, ...] = (MAX_POSE_VALUE,)
) -> np.ndarray:
    """The ``expected`` numbers of a row, each finite; ``limits``: the largest magnitude of each
    column (the last one repeats for the columns after it)."""
    fields = text.replace(",", " ").split()
    if len(fields) != expected:
        raise InputError(path, f"expected {expected} numbers ({what}), got {len(fields)}", line=lineno)
    try:
        values = np.array([float(f) for f in fields])
    except ValueError:
        bad = next(f for f in fields if not _is_float(f))
        raise InputError(path, f"expected a number, got {bad!r} ({what})", line=lineno) from None
    if not np.all(np.isfinite(values)):
        raise InputError(path, f"non-finite value (NaN or inf) in {what}", line=lineno)
    limit = np.array([limits[min(k, len(limits) - 1)] for k in range(expected)])
    big = np.nonzero(np.abs(values) > limit)[0]
    if big.size:
        k = int(big[0])
        unit = "timestamps are seconds" if limit[k] == MAX_TIMESTAMP_S else "positions are metres"
        raise InputError(
            path,
            f"implausible value {fields[k]} in {what}: more than {limit[k]:g} in magnitude ({unit})",
            line=lineno,
        )
    return values


def _is_float(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


#: how much of a text file is looked at for binary data before the whole of it is read
_SNIFF_BYTES = 8192


def data_lines(path: str | os.PathLike):
    """Yield (line number, stripped text) of lines that are neither blank nor ``#`` comments.

    CRLF or CR line ends and a UTF-8 byte-order mark are accepted. A comment may be in any
    encoding (a Latin-1 ``# caméra`` is skipped like any comment); a data line must be UTF-8,
    else InputError with its line and the byte. A FIFO, a device, a folder or a symlink loop is
    refused before it is opened (:func:`pairvo.core.inputs.check_input`)."""
    path = check_input(path, Expect.FILE, "text file", missing="file not found")
    try:
        with open(path, "rb") as fh:
            # an image, a video, a checkpoint … (no text holds a NUL byte): refused from its first
            # bytes, before a multi-GB file is read whole
            if b"\0" in fh.read(_SNIFF_BYTES):
                raise InputError(path, "not a text file (binary data)")
            fh.seek(0)
            data = fh.read()
    except FileNotFoundError:  # removed since the check
        raise InputError(path, "file not found") from None
    except PermissionError:
        raise InputError(path, "permission denied") from None
    if b"\0" in data:
        raise InputError(path, "not a text file (binary data)")
    for lineno, raw in enumerate(data.removeprefix(codecs.BOM_UTF8).splitlines(), 1):
        stripped = raw.strip()
        if not stripped or stripped.startswith(b"#"):
            continue
        try:
            yield lineno, stripped.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise InputError(
                path, f"not UTF-8 text (byte 0x{stripped[exc.start]:02x}): save the file as UTF-8", line=lineno
            ) from None


def time_order(stamps: np.ndarray, path: str | os.PathLike | None, lines: np.ndarray | None = None) -> np.ndarray:
    """Row indices that put ``stamps`` (N,) in time order with repeated timestamps dropped.

    This is how real files are read (evo reads them as they are; TUM RGB-D ground truth has
    a timestamp repeated on consecutive rows): rows out of order are sorted (stable), and of
    rows with the same timestamp the first one in the file is kept. Each repair is logged once
    as a warning naming the file (and the first line concerned when ``lines`` (N,) is given).
    Returns increasing-time indices (M,), M <= N.
    """
    stamps = np.asarray(stamps)
    n = len(stamps)
    if n < 2 or bool(np.all(np.diff(stamps) > 0)):
        return np.arange(n)

    def at(k: int) -> str:
        return f"line {int(lines[k])}" if lines is not None else f"entry {k + 1}"

    back = np.nonzero(np.diff(stamps) < 0)[0]
    order = np.argsort(stamps, kind="stable")
    if back.size:
        logger.warning("%s: rows are not in time order (first at %s): sorted by timestamp", path, at(int(back[0]) + 1))
    s = stamps[order]
    keep = np.r_[True, np.diff(s) > 0]
    dropped = int((~keep).sum())
    if dropped:
        first = int(order[np.nonzero(~keep)[0][0]])
        logger.warning(
            "%s: %d row(s) with a repeated timestamp dropped, the first row of each timestamp kept "
            "(first repeat at %s)",
            path,
            dropped,
            at(first),
        )
    return order[keep]


def _check_rotation(path: Path, lineno: int, R: np.ndarray, tol: float) -> None:
    err = float(orthonormality_error(R))
    if not err <= tol:
        raise InputError(path, f"rotation is not orthonormal with det +1 (deviation {err:.2g} > {tol:g})", line=lineno)


def read_kitti_poses(path: str | os.PathLike, rot_tol: float = ORTHONORMAL_TOL) -> np.ndarray:
    """Read a KITTI pose file. Returns (N, 4, 4)."""
    path = Path(path)
    poses = []
    for lineno, text in data_lines(path):
        values = _numbers(path, lineno, text, 12, "a 3x4 row-major pose")
        T = np.eye(4)
        T[:3, :4] = values.reshape(3, 4)
        _check_rotation(path, lineno, T[:3, :3], rot_tol)
        poses.append(T)
    if not poses:
        raise InputError(path, "no poses in file")
    return np.stack(poses)


def read_tum(path: str | os.PathLike, quat_tol: float = 1e-2) -> Trajectory:
    """Read a TUM trajectory (``timestamp tx ty tz qx qy qz qw``, ``#`` comments allowed).

    Rows out of time order are sorted and rows repeating a timestamp dropped (the first kept),
    each repair logged: see :func:`time_order`."""
    path = Path(path)
    stamps, poses, lines = [], [], []
    for lineno, text in data_lines(path):
        v = _numbers(path, lineno, text, 8, "timestamp tx ty tz qx qy qz qw", (MAX_TIMESTAMP_S, MAX_POSE_VALUE))
        norm = float(np.linalg.norm(v[4:]))
        if abs(norm - 1.0) > quat_tol:
            raise InputError(path, f"quaternion norm is {norm:.4g}, expected a unit quaternion", line=lineno)
        stamps.append(v[0])
        lines.append(lineno)
        poses.append(make_pose(quat_to_matrix(v[4:], QuatOrder.XYZW), v[1:4]))
    if not poses:
        raise InputError(path, "no poses in file")
    idx = time_order(np.array(stamps), path, np.array(lines))
    return Trajectory(np.stack(poses)[idx], np.array(stamps)[idx])


def read_timestamps(path: str | os.PathLike) -> np.ndarray:
    """Read one timestamp (seconds) per line, as in KITTI ``times.txt``."""
    path = Path(path)
    out = []
    for lineno, text in data_lines(path):
        out.append(_numbers(path, lineno, text, 1, "a timestamp in seconds", (MAX_TIMESTAMP_S,))[0])
    if not out:
        raise InputError(path, "no timestamps in file")
    return np.array(out)


def read_trajectory(
    path: str | os.PathLike, fmt: TrajectoryFormat | str, times: str | os.PathLike | None = None
) -> Trajectory:
    """Read a trajectory file in ``fmt``; for KITTI, ``times`` optionally gives timestamps."""
    fmt = parse_format(fmt)
    if fmt is TrajectoryFormat.TUM:
        if times is not None:  # ignored, it would look used
            raise InputError(times, f"a times file is for KITTI poses; the TUM rows of {path} carry their timestamps")
        return read_tum(path)
    poses = read_kitti_poses(path)
    stamps = None
    if times is not None:
        stamps = read_timestamps(times)
        if len(stamps) != len(poses):
            raise InputError(times, f"{len(stamps)} timestamps for {len(poses)} poses in {path}")
    return Trajectory(poses, stamps)


def parse_format(fmt: TrajectoryFormat | str) -> TrajectoryFormat:
    try:
        return TrajectoryFormat(fmt)
    except ValueError:
        choices = ", ".join(f.value for f in TrajectoryFormat)
        raise InputError(None, f"unknown trajectory format {fmt!r}, expected one of: {choices}") from None


def format_kitti_row(T: np.ndarray) -> str:
    """One KITTI row: the top 3×4 of ``T``, row-major, 9 significant digits."""
    return " ".join(f"{x:.9e}" for x in np.asarray(T, dtype=np.float64)[:3, :4].ravel())


def format_tum_row(timestamp: float, T: np.ndarray) -> str:
    """One TUM row: ``timestamp tx ty tz qx qy qz qw``."""
    T = np.asarray(T, dtype=np.float64)
    q = matrix_to_quat(T[:3, :3], QuatOrder.XYZW)
    vals = [*T[:3, 3], *q]
    return f"{timestamp:.6f} " + " ".join(f"{x:.9e}" for x in vals)


def write_kitti(path: str | os.PathLike, poses: np.ndarray | Trajectory) -> Path:
    """Write poses (N, 4, 4) as a KITTI file, atomically. Returns the path."""
    poses = poses.poses if isinstance(poses, Trajectory) else np.asarray(poses)
    path = Path(path)
    atomic_write_text(path, "".join(format_kitti_row(T) + "\n" for T in poses))
    return path


def write_tum(path: str | os.PathLike, traj: Trajectory) -> Path:
    """Write a trajectory with timestamps as a TUM file, atomically. Returns the path."""
    if traj.timestamps is None:
        raise ValueError("a TUM file needs timestamps")
    path = Path(path)
    atomic_write_text(path, "".join(format_tum_row(t, T) + "\n" for t, T in zip(traj.timestamps, traj.poses)))
    return path


def write_trajectory(path: str | os.PathLike, traj: Trajectory, fmt: TrajectoryFormat | str) -> Path:
    fmt = parse_format(fmt)
    return write_tum(path, traj) if fmt is TrajectoryFormat.TUM else write_kitti(path, traj)


def associate(
    stamps_a: np.ndarray, stamps_b: np.ndarray, max_diff: float = 0.01, offset_b: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Match timestamps: for each stamp of the shorter series, the nearest of the other.

    Pairs further apart than ``max_diff`` seconds are dropped. Returns index arrays
    ``(idx_a, idx_b)`` of equal length, increasing in ``idx`` of the shorter series.
    """
    a = np.asarray(stamps_a, dtype=np.float64)
    b = np.asarray(stamps_b, dtype=np.float64) + offset_b
    swap = len(b) <= len(a)  # equal lengths: start from b, as evo does
    short, long_ = (b, a) if swap else (a, b)
    order = np.argsort(long_, kind="stable")
    sorted_long = long_[order]
    pos = np.clip(np.searchsorted(sorted_long, short), 1, max(len(long_) - 1, 1))
    left, right = sorted_long[pos - 1], sorted_long[np.minimum(pos, len(long_) - 1)]
    # Ties go to the earlier stamp, as a linear scan with argmin would.
    pick = np.where(np.abs(short - left) <= np.abs(right - short), pos - 1, pos)
    pick = np.minimum(pick, len(long_) - 1)
    nearest = order[pick]
    ok = np.abs(long_[nearest] - short) <= max_diff
    idx_short = np.nonzero(ok)[0]
    idx_long = nearest[ok]
    return (idx_long, idx_short) if swap else (idx_short, idx_long)
