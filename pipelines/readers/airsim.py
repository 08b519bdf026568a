"""AirSim recordings: ``airsim_rec.txt`` (one pose per image) and ``images/``."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pairvo.core.errors import InputError
from pairvo.core.geometry import QuatOrder, make_pose, quat_to_matrix

from .base import CameraIntrinsics, SequenceReader, image_size, read_gray, require_file
from .common import (
    IntrinsicsLike,
    check_unit_quaternions,
    data_lines,
    intrinsics_source,
    parse_numbers,
    sized_intrinsics,
    time_order,
)

#: Camera axes (x right, y down, z forward) in AirSim's NED body axes (x forward, y right,
#: z down): the columns are camera x → body y, camera y → body z, camera z → body x.
R_BODY_CAM = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
T_BODY_CAM = make_pose(R_BODY_CAM, np.zeros(3))

#: Column order when the file has no header naming its columns.
DEFAULT_COLUMNS = ("TimeStamp", "POS_X", "POS_Y", "POS_Z", "Q_X", "Q_Y", "Q_Z", "Q_W", "ImageFile")


class AirSimReader(SequenceReader):
    """Images of an AirSim recording with their camera-to-world poses.

    Rows of ``airsim_rec.txt`` are ``timestamp x y z qx qy qz qw filename`` (milliseconds,
    NED metres, quaternion x y z w). A header line (``TimeStamp ...`` / ``VehicleName ...``)
    that names the columns — AirSim itself writes ``Q_W`` before ``Q_X`` — is honoured, so
    either order reads correctly; ``#`` lines are skipped. Several image files joined by ``;``
    (multi-camera recordings) → the first is used.

    Poses are ``T_world_body @ T_BODY_CAM`` in camera axes (x right, y down, z forward), world
    still NED. Default intrinsics are AirSim's default camera, 90° horizontal FOV:
    ``fx = fy = cx = width / 2``, ``cy = height / 2``, size from the first image;
    ``intrinsics`` (CameraIntrinsics or calibration file) overrides them.
    """

    kind = "airsim"

    def __init__(self, path: str | os.PathLike, intrinsics: IntrinsicsLike | None = None):
        path = Path(path)
        if not path.is_dir():
            raise InputError(path, "AirSim recording folder does not exist")
        super().__init__(path, path.resolve().name)
        rec = require_file(path / "airsim_rec.txt", "recording log airsim_rec.txt")
        self._image_dir = path / "images"
        if not self._image_dir.is_dir():
            raise InputError(self._image_dir, "missing image folder images/")

        columns = list(DEFAULT_COLUMNS)
        stamps: list[float] = []
        values, files, lines = [], [], []
        for lineno, text in data_lines(rec):
            fields = text.split()
            if not stamps and fields[0].lower() in ("timestamp", "vehiclename"):
                columns = self._header_columns(fields)
                continue
            if len(fields) != len(columns):
                raise InputError(
                    rec, f"expected {len(columns)} fields ({' '.join(columns)}), got {len(fields)}", line=lineno
                )
            row = dict(zip(columns, fields))
            nums = parse_numbers(
                rec, lineno, [row[c] for c in DEFAULT_COLUMNS[:8]], "timestamp [ms], position NED [m], quaternion"
            )
            stamps.append(nums[0] / 1000.0)
            values.append(nums[1:])
            files.append(row["ImageFile"].split(";")[0])
            lines.append(lineno)
        if not stamps:
            raise InputError(rec, "no recorded frames")
        v = np.stack(values)
        check_unit_quaternions(v[:, 3:7], rec, np.array(lines))
        order = time_order(np.array(stamps), rec, np.array(lines))  # sorted, repeats dropped (logged)
        self._timestamps, v, files = np.array(stamps)[order], v[order], [files[i] for i in order]
        T_world_body = make_pose(quat_to_matrix(v[:, 3:7], QuatOrder.XYZW), v[:, :3])
        self._poses = T_world_body @ T_BODY_CAM
        self._files = files
        self._intrinsics_src = intrinsics_source(intrinsics)
        self._intrinsics: CameraIntrinsics | None = None

    @staticmethod
    def _header_columns(fields: list[str]) -> list[str]:
        """Columns named by a header in AirSim's own names; any other header is just skipped."""
        by_lower = {c.lower(): c for c in DEFAULT_COLUMNS}
        named = [by_lower.get(f.lower(), f) for f in fields]
        return named if set(DEFAULT_COLUMNS) <= set(named) else list(DEFAULT_COLUMNS)

    @property
    def intrinsics(self) -> CameraIntrinsics:
        if self._intrinsics is None:
            if self._intrinsics_src is None:
                w, h = image_size(self._image_dir / self._files[0])
                self._intrinsics = CameraIntrinsics(w / 2, w / 2, w / 2, h / 2, w, h)
            else:
                self._intrinsics = sized_intrinsics(self._intrinsics_src, self._image_dir / self._files[0])
        return self._intrinsics

    def read_image(self, index: int) -> np.ndarray:
        return read_gray(self._image_dir / self._files[index])

    def frame_name(self, index: int) -> str:
        return str(self._image_dir / self._files[index])

    def input_files(self) -> list[Path | None]:
        return [self.root, self.root / "airsim_rec.txt", self._image_dir, *(self._image_dir / f for f in self._files)]
