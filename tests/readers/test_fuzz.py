"""Fuzzing every reader and trajectory format: truncated, empty, binary, CRLF, comma-separated, NaN,
out-of-order, repeated and otherwise damaged inputs give a clear error (a PairvoError naming the
file) or a documented repair (rows sorted, repeats dropped, blank and comment lines skipped),
never a traceback."""

from __future__ import annotations

import random
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pairvo.core.errors import InputError, PairvoError
from pairvo.core.trajectory_io import read_kitti_poses, read_timestamps, read_tum
from pairvo.pipelines.readers import (
    AirSimReader,
    EurocReader,
    ImageFolderReader,
    KittiReader,
    TumReader,
    VideoReader,
    read_camera_matrix,
    read_gray,
    read_speeds,
)

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)

W, H, N = 64, 48, 4


def _pose_row(i: int) -> list[float]:
    return [1, 0, 0, 0.1 * i, 0, 1, 0, 0, 0, 0, 1, 0.5 * i]


KITTI_POSES = "".join(" ".join(f"{v:g}" for v in _pose_row(i)) + "\n" for i in range(N))
TUM_TRAJ = "# timestamp tx ty tz qx qy qz qw\n" + "".join(
    f"{1305031102.0 + 0.1 * i:.4f} {0.1 * i} 0 {0.5 * i} 0 0 0 1\n" for i in range(N)
)
TIMES = "".join(f"{0.1 * i:.6e}\n" for i in range(N))
CALIB = "P0: 200 0 32 0 0 200 24 0 0 0 1 0\nP1: 200 0 32 -50 0 200 24 0 0 0 1 0\n"
SPEEDS = "".join(f"{10 + 0.1 * i}\n" for i in range(N))
RGB_TXT = "# timestamp filename\n" + "".join(f"{1305031102.0 + 0.1 * i:.4f} rgb/{i}.png\n" for i in range(N))
EUROC_CSV = "#timestamp [ns],filename\n" + "".join(
    f"{1403636579763555584 + 50_000_000 * i},{i}.png\n" for i in range(N)
)
EUROC_GT = "#timestamp,p_x,p_y,p_z,q_w,q_x,q_y,q_z,v_x,v_y,v_z\n" + "".join(
    f"{1403636579763555584 + 50_000_000 * i},{0.1 * i},0,0,1,0,0,0,0,0,0\n" for i in range(N)
)
SENSOR_YAML = (
    "%YAML:1.0\nsensor_type: camera\nT_BS:\n  cols: 4\n  rows: 4\n  data: [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, "
    "0, 0, 0, 1]\nresolution: [64, 48]\ncamera_model: pinhole\nintrinsics: [200, 200, 32, 24]\n"
    "distortion_model: radial-tangential\ndistortion_coefficients: [0.01, -0.01, 0.0, 0.0]\n"
)
AIRSIM_REC = "TimeStamp\tPOS_X\tPOS_Y\tPOS_Z\tQ_W\tQ_X\tQ_Y\tQ_Z\tImageFile\n" + "".join(
    f"{1000 + 100 * i}\t{0.1 * i}\t0\t0\t1\t0\t0\t0\timg_{i}.png\n" for i in range(N)
)

KINDS = (
    "truncated",
    "empty",
    "binary",
    "crlf",
    "comma",
    "nan",
    "inf",
    "shuffled",
    "repeated",
    "token",
    "bom",
    "blank_and_comments",
    "swap_columns",
    "drop_line",
    "extra_field",
)


@st.composite
def mutated(draw, text: str) -> bytes:
    """``text`` damaged one way (or left as it is): the kinds of file a user has on disk."""
    kind = draw(st.sampled_from(KINDS + ("none",)))
    lines = text.splitlines(keepends=True)
    rnd = random.Random(draw(st.integers(0, 2**16)))
    if kind == "truncated":
        return text.encode()[: draw(st.integers(0, len(text)))]
    if kind == "empty":
        return b""
    if kind == "binary":
        return draw(st.binary(max_size=200))
    if kind == "crlf":
        return text.replace("\n", "\r\n").encode()
    if kind == "comma":
        return text.replace(" ", ",").replace("\t", ",").encode()
    if kind in ("nan", "inf", "token"):
        tokens = text.replace("\n", " \n ").split(" ")
        idx = [k for k, t in enumerate(tokens) if t.strip() and t.strip()[0] in "0123456789-."]
        if idx:
            k = rnd.choice(idx)
            tokens[k] = {
                "nan": "nan",
                "inf": "-inf",
                "token": draw(st.sampled_from(["x", "1e999", "", "0x10", "--1", "1,5", "\x00"])),
            }[kind]
        return " ".join(tokens).replace(" \n ", "\n").encode()
    if kind == "shuffled":
        rnd.shuffle(lines)
    elif kind == "repeated" and lines:
        k = rnd.randrange(len(lines))
        lines.insert(k, lines[k])
    elif kind == "bom":
        return b"\xef\xbb\xbf" + text.encode()
    elif kind == "blank_and_comments":
        lines = ["# a comment\n", "\n"] + [ln + "\n" if k % 2 else ln for k, ln in enumerate(lines)] + ["\n", "   \n"]
    elif kind == "swap_columns" and lines:
        k = rnd.randrange(len(lines))
        f = lines[k].split()
        rnd.shuffle(f)
        lines[k] = " ".join(f) + "\n"
    elif kind == "drop_line" and lines:
        del lines[rnd.randrange(len(lines))]
    elif kind == "extra_field" and lines:
        k = rnd.randrange(len(lines))
        lines[k] = lines[k].rstrip("\n") + " 7\n"
    return "".join(lines).encode()


def clean(fn):
    """``fn()``'s value, or None when it refused the input the documented way (a PairvoError)."""
    try:
        return fn()
    except PairvoError as exc:
        assert str(exc).strip() and "\n" not in str(exc), repr(exc)  # one line
        assert not isinstance(exc, InputError) or exc.path, repr(exc)  # naming the file
        return None


def _write(path: Path, data: bytes | str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


def read_fuzzed(name: str, data: bytes | str, read):
    """``read`` (a file reader) on ``data`` written to a temporary file ``name``: :func:`clean`'s value."""
    with tempfile.TemporaryDirectory() as d:
        return clean(lambda: read(_write(Path(d) / name, data)))


def _png(path: Path, k: int = 0, size: tuple[int, int] = (W, H)) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    img = (np.random.default_rng(k).random((size[1], size[0])) * 255).astype(np.uint8)
    cv2.imwrite(str(path), img)


def _mutate_and_read(root: Path, files: dict[str, str], which: str, data, open_reader) -> None:
    """Write ``files`` under ``root`` with ``which`` mutated, then open and read: clean errors only."""
    for name, text in files.items():
        _write(root / name, data.draw(mutated(text)) if name == which else text)
    reader = clean(open_reader)
    if reader is not None:
        clean(lambda: _exercise(reader))


def _exercise(reader) -> None:
    """Everything a job touches on a reader; only PairvoErrors may come out (checked by clean)."""
    n = len(reader)
    assert n >= 1
    stamps = reader.timestamps
    assert len(stamps) == n and np.all(np.diff(stamps) > 0), "timestamps must come out strictly increasing"
    if reader.poses is not None:
        assert reader.poses.shape == (n, 4, 4)
    K = reader.intrinsics
    assert K.width > 0 and K.height > 0
    for i in (0, n - 1):
        clean(lambda i=i: reader.read_frame(i))
        clean(lambda i=i: reader.read_sized_image(i))


# ------------------------------------------------------------------------------------------ text formats


@FUZZ
@given(data=mutated(KITTI_POSES))
def test_kitti_pose_files(data):
    poses = read_fuzzed("poses.txt", data, read_kitti_poses)
    if poses is not None:
        assert poses.ndim == 3 and poses.shape[1:] == (4, 4) and np.isfinite(poses).all()


@FUZZ
@given(data=mutated(TUM_TRAJ))
def test_tum_trajectory_files(data):
    traj = read_fuzzed("traj.txt", data, read_tum)
    if traj is not None:  # the documented repair: sorted, repeated timestamps dropped
        assert np.all(np.diff(traj.timestamps) > 0) and np.isfinite(traj.poses).all()


@FUZZ
@given(data=mutated(TIMES))
def test_timestamp_files(data):
    t = read_fuzzed("times.txt", data, read_timestamps)
    if t is not None:
        assert t.ndim == 1 and np.isfinite(t).all()


@FUZZ
@given(data=mutated(CALIB))
def test_calibration_files(data):
    K = read_fuzzed("calib.txt", data, read_camera_matrix)
    if K is not None:
        assert K.shape == (3, 3) and K[0, 0] > 0 and K[1, 1] > 0


@FUZZ
@given(data=mutated(SPEEDS))
def test_speed_label_files(data):
    s = read_fuzzed("train.txt", data, read_speeds)
    if s is not None:
        assert np.isfinite(s).all()


@FUZZ
@given(data=st.one_of(st.binary(max_size=300), mutated("\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")))
def test_image_files(data):
    read_fuzzed("0.png", data, read_gray)


# ------------------------------------------------------------------------------------------ readers


@FUZZ
@given(which=st.sampled_from(["calib.txt", "times.txt", "poses.txt"]), data=st.data())
def test_kitti_reader(which, data):
    files = {"calib.txt": CALIB, "times.txt": TIMES, "poses.txt": KITTI_POSES}
    with tempfile.TemporaryDirectory() as d:
        root = Path(d) / "06"
        for i in range(N):
            _png(root / "image_0" / f"{i:06d}.png", i, (W, H) if i != 2 else (2 * W, 2 * H))  # one odd frame
        _mutate_and_read(root, files, which, data, lambda: KittiReader(root))


@FUZZ
@given(which=st.sampled_from(["rgb.txt", "groundtruth.txt", "camera.txt"]), data=st.data())
def test_tum_reader(which, data):
    files = {"rgb.txt": RGB_TXT, "groundtruth.txt": TUM_TRAJ, "camera.txt": "200 200 32 24\n"}
    with tempfile.TemporaryDirectory() as d:
        root = Path(d) / "rgbd_dataset"
        for i in range(N):
            _png(root / "rgb" / f"{i}.png", i)
        _mutate_and_read(root, files, which, data, lambda: TumReader(root))


@FUZZ
@given(
    which=st.sampled_from(["cam0/data.csv", "cam0/sensor.yaml", "state_groundtruth_estimate0/data.csv"]), data=st.data()
)
def test_euroc_reader(which, data):
    files = {
        "cam0/data.csv": EUROC_CSV,
        "cam0/sensor.yaml": SENSOR_YAML,
        "state_groundtruth_estimate0/data.csv": EUROC_GT,
    }
    with tempfile.TemporaryDirectory() as d:
        mav = Path(d) / "MH_01" / "mav0"
        for i in range(N):
            _png(mav / "cam0" / "data" / f"{i}.png", i)
        _mutate_and_read(mav, files, which, data, lambda: EurocReader(mav.parent))


@FUZZ
@given(data=mutated(AIRSIM_REC))
def test_airsim_reader(data):
    with tempfile.TemporaryDirectory() as d:
        root = Path(d) / "rec"
        for i in range(N):
            _png(root / "images" / f"img_{i}.png", i)
        _write(root / "airsim_rec.txt", data)
        reader = clean(lambda: AirSimReader(root))
        if reader is not None:
            clean(lambda: _exercise(reader))


@FUZZ
@given(which=st.sampled_from(["poses", "times", "calib"]), fmt=st.sampled_from(["kitti", "tum"]), data=st.data())
def test_image_folder_reader(which, fmt, data):
    files = {"poses": KITTI_POSES if fmt == "kitti" else TUM_TRAJ, "times": TIMES, "calib": "200 200 32 24\n"}
    with tempfile.TemporaryDirectory() as d:
        root = Path(d) / "images"
        for i in range(N):
            _png(root / f"{i}.png", i)
        paths = {
            name: _write(Path(d) / f"{name}.txt", data.draw(mutated(text)) if name == which else text)
            for name, text in files.items()
        }
        reader = clean(
            lambda: ImageFolderReader(root, paths["calib"], poses=paths["poses"], times=paths["times"], pose_format=fmt)
        )
        if reader is not None:
            clean(lambda: _exercise(reader))


@pytest.fixture(scope="module")
def video_bytes(tmp_path_factory) -> bytes:
    path = tmp_path_factory.mktemp("video") / "v.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (W, H))
    for i in range(N):
        writer.write(cv2.cvtColor((np.random.default_rng(i).random((H, W)) * 255).astype(np.uint8), cv2.COLOR_GRAY2BGR))
    writer.release()
    return path.read_bytes()


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture], derandomize=True)
@given(cut=st.floats(0.0, 1.0), garbage=st.binary(max_size=64), speeds=mutated(SPEEDS))
def test_video_reader(video_bytes, cut, garbage, speeds):
    with tempfile.TemporaryDirectory() as d:
        video = _write(Path(d) / "v.avi", video_bytes[: int(len(video_bytes) * cut)] + garbage)
        labels = _write(Path(d) / "v.txt", speeds)
        calib = _write(Path(d) / "c.txt", "200 200 32 24\n")
        reader = clean(lambda: VideoReader(video, calib, speeds=labels))
        if reader is not None:
            clean(lambda: _exercise(reader))
