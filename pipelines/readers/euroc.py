"""EuRoC MAV layout: ``mav0/cam0/{data.csv, data/, sensor.yaml}`` and ``mav0/state_groundtruth_estimate0``."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from pairvo.configs import parse_yaml
from pairvo.core.errors import FrameSizeError, InputError
from pairvo.core.geometry import QuatOrder, is_rotation, make_pose, quat_to_matrix

from .base import CameraIntrinsics, SequenceReader, read_gray, require_file
from .common import check_unit_quaternions, data_lines, match_frames, parse_numbers, time_order

#: Ground truth (200 Hz) is matched to camera stamps (20 Hz) within this many seconds.
EUROC_MAX_DIFF = 0.005


def read_sensor_yaml(path: Path) -> dict:
    """Parse a EuRoC ``sensor.yaml``; the OpenCV ``%YAML:1.0`` directive pyyaml rejects is blanked."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(path, "not a text file (expected sensor.yaml's YAML)") from None
    # Blank rather than drop the directive so YAML error line numbers stay those of the file.
    text = "\n".join("" if ln.startswith("%YAML") else ln for ln in text.split("\n"))
    data = parse_yaml(text, path)  # data, not a config: the same loader for the same file:line errors
    if not isinstance(data, dict):
        raise InputError(path, "expected a YAML mapping of camera parameters")
    return data


def _yaml_numbers(path: Path, data: dict, key: str, count: int | tuple[int, ...]) -> np.ndarray:
    value = data.get(key)
    if isinstance(value, dict):  # T_BS: {cols, rows, data: [...]}
        value = value.get("data")
    counts = (count,) if isinstance(count, int) else count
    try:
        arr = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        arr = None
    if value is None or arr is None or arr.size not in counts or not np.all(np.isfinite(arr)):
        raise InputError(path, f"'{key}' must be a list of {' or '.join(map(str, counts))} numbers, got {value!r}")
    return arr


class EurocReader(SequenceReader):
    """Left camera ``cam0`` of a EuRoC MAV sequence (``path`` holds ``mav0/``).

    EuRoC images are distorted: :meth:`read_image` undistorts them with OpenCV
    (``cv2.initUndistortRectifyMap`` + ``cv2.remap``, i.e. ``cv2.undistort``, using the
    radial-tangential — or ``equidistant`` fisheye — coefficients of ``sensor.yaml``) onto
    the *same* K, so :attr:`intrinsics` is the pinhole K of ``sensor.yaml``.

    Timestamps are the camera's nanoseconds as seconds. Poses are ``T_world_body @ T_BS``
    (body pose of ``state_groundtruth_estimate0``, quaternion w x y z, times the body←camera
    extrinsic ``T_BS``), matched to frames within 5 ms; frames without a match are dropped
    when any match (:attr:`dropped` counts them), and poses is None when none do.
    """

    kind = "euroc"

    def __init__(self, path: str | os.PathLike, undistort: bool = True):
        path = Path(path)
        mav = path / "mav0"
        if not mav.is_dir():
            raise InputError(mav, "EuRoC sequence folder must contain mav0/")
        super().__init__(path, path.resolve().name)
        cam = mav / "cam0"
        data_csv = require_file(cam / "data.csv", "image list cam0/data.csv")
        self._image_dir = cam / "data"
        if not self._image_dir.is_dir():
            raise InputError(self._image_dir, "missing image folder cam0/data/")

        ns, files, lines = [], [], []
        for lineno, text in data_lines(data_csv):
            fields = [f.strip() for f in text.split(",")]
            if len(fields) != 2:
                raise InputError(data_csv, f"expected 'timestamp [ns],filename', got {len(fields)} fields", line=lineno)
            try:
                ns.append(int(fields[0]))
            except ValueError:
                raise InputError(
                    data_csv, f"expected an integer timestamp in ns, got {fields[0]!r}", line=lineno
                ) from None
            files.append(fields[1])
            lines.append(lineno)
        if not ns:
            raise InputError(data_csv, "no images listed")
        order = time_order(np.array(ns, dtype=np.int64), data_csv, np.array(lines))  # sorted, repeats dropped
        stamps = np.array(ns, dtype=np.int64)[order] * 1e-9
        files = [files[i] for i in order]

        sensor = require_file(cam / "sensor.yaml", "camera calibration cam0/sensor.yaml")
        cfg = read_sensor_yaml(sensor)
        self.T_BS = _yaml_numbers(sensor, cfg, "T_BS", 16).reshape(4, 4)
        if not is_rotation(self.T_BS[:3, :3]) or not np.allclose(self.T_BS[3], [0, 0, 0, 1]):
            raise InputError(sensor, "T_BS is not a rigid transform (rotation + translation, last row 0 0 0 1)")
        fu, fv, cu, cv = _yaml_numbers(sensor, cfg, "intrinsics", 4)
        w, h = (int(x) for x in _yaml_numbers(sensor, cfg, "resolution", 2))
        self.distortion_model = str(cfg.get("distortion_model", "radial-tangential"))
        if self.distortion_model not in ("radial-tangential", "equidistant"):
            raise InputError(
                sensor,
                f"unsupported distortion_model {self.distortion_model!r}, expected radial-tangential or equidistant",
            )
        self.distortion = _yaml_numbers(
            sensor, cfg, "distortion_coefficients", 4 if self.distortion_model == "equidistant" else (4, 5)
        )
        try:
            self._intrinsics = CameraIntrinsics(float(fu), float(fv), float(cu), float(cv), w, h)
        except ValueError as exc:
            raise InputError(sensor, str(exc)) from None
        self._undistort = undistort and bool(np.any(self.distortion))
        self._maps: tuple[np.ndarray, np.ndarray] | None = None

        self.dropped = 0
        self._poses = None
        gt_csv = mav / "state_groundtruth_estimate0" / "data.csv"
        if gt_csv.is_file():
            gt_stamps, T_world_body = _read_groundtruth(gt_csv)
            idx_img, idx_gt = match_frames(stamps, gt_stamps, EUROC_MAX_DIFF)
            if len(idx_img):
                self.dropped = len(stamps) - len(idx_img)
                stamps, files = stamps[idx_img], [files[i] for i in idx_img]
                self._poses = T_world_body[idx_gt] @ self.T_BS
        self._timestamps, self._files = stamps, files

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    def frame_name(self, index: int) -> str:
        return str(self._image_dir / self._files[index])

    def input_files(self) -> list[Path | None]:
        cam, mav = self._image_dir.parent, self._image_dir.parent.parent
        return [
            self.root,
            cam / "data.csv",
            cam / "sensor.yaml",
            mav / "state_groundtruth_estimate0" / "data.csv",
            self._image_dir,
            *(self._image_dir / f for f in self._files),
        ]

    def read_image(self, index: int) -> np.ndarray:
        path = self._image_dir / self._files[index]
        img = read_gray(path)
        k = self._intrinsics
        if img.shape != (k.height, k.width):
            raise FrameSizeError(path, f"image is {img.shape[1]}x{img.shape[0]}, sensor.yaml says {k.width}x{k.height}")
        if not self._undistort:
            return img
        if self._maps is None:
            K, size = k.K, (k.width, k.height)
            if self.distortion_model == "equidistant":
                self._maps = cv2.fisheye.initUndistortRectifyMap(K, self.distortion, np.eye(3), K, size, cv2.CV_16SC2)
            else:
                self._maps = cv2.initUndistortRectifyMap(K, self.distortion, None, K, size, cv2.CV_16SC2)
        map1, map2 = self._maps
        return cv2.remap(img, map1, map2, cv2.INTER_LINEAR)


def _read_groundtruth(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``state_groundtruth_estimate0/data.csv`` → stamps (N,) s and T_world_body (N, 4, 4)."""
    ns, rows, lines = [], [], []
    for lineno, text in data_lines(path):
        fields = [f.strip() for f in text.split(",")]
        if len(fields) < 8:
            raise InputError(
                path, f"expected at least 8 columns (timestamp, p xyz, q wxyz), got {len(fields)}", line=lineno
            )
        try:
            ns.append(int(fields[0]))
        except ValueError:
            raise InputError(path, f"expected an integer timestamp in ns, got {fields[0]!r}", line=lineno) from None
        rows.append(parse_numbers(path, lineno, fields[1:8], "p_RS_R xyz, q_RS wxyz"))
        lines.append(lineno)
    if not rows:
        raise InputError(path, "no ground-truth rows")
    v = np.stack(rows)
    check_unit_quaternions(v[:, 3:7], path, np.array(lines))
    order = time_order(np.array(ns, dtype=np.int64), path, np.array(lines))  # sorted, repeats dropped
    v = v[order]
    T_world_body = make_pose(quat_to_matrix(v[:, 3:7], QuatOrder.WXYZ), v[:, :3])
    return np.array(ns, dtype=np.int64)[order] * 1e-9, T_world_body
