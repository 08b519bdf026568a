"""bag: sources (ROS 1 .bag, ROS 2 .db3 and .mcap) on small bags written here with rosbags' writers:
frames, camera and stamps read back; vo-infer and extract-features on a bag give what they give on
the same frames as an image folder; bad bags refused in one line."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from cli_assertions import one_line_error
from infer_helpers import CX, CY, FX, FY, write_frames
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

from pairvo.core.errors import ConfigError, InputError
from pairvo.core.trajectory_io import read_tum
from pairvo.features.pair_tables import read_manifest
from pairvo.pipelines import extract_features, infer
from pairvo.pipelines.readers import BagReader, open_input, read_gray
from pairvo.pipelines.readers.bag import CAMERA_INFO, COMPRESSED, IMAGE

#: ROS 1 .bag, ROS 2 sqlite3 and ROS 2 mcap: every storage rosbags writes
FORMATS = ("ros1", "db3", "mcap")
T0_NS = 1_700_000_000_000_000_000
K_SMALL = np.array([[60.0, 0, 32.0], [0, 61.0, 24.0], [0, 0, 1]])


def typestore(fmt: str) -> Any:
    return get_typestore(Stores.ROS1_NOETIC if fmt == "ros1" else Stores.ROS2_HUMBLE)


def header(ts: Any, ns: int) -> Any:
    stamp = ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    Header = ts.types["std_msgs/msg/Header"]
    extra = {"seq": 0} if "seq" in Header.__dataclass_fields__ else {}  # ROS 1's header has a seq
    return Header(stamp=stamp, frame_id="cam", **extra)


def image_msg(ts: Any, ns: int, img: np.ndarray, encoding: str = "mono8") -> Any:
    data = np.ascontiguousarray(img.astype("<u2") if img.dtype == np.uint16 else img).view(np.uint8).ravel()
    h, w = img.shape[:2]
    return ts.types[IMAGE](
        header=header(ts, ns), height=h, width=w, encoding=encoding, is_bigendian=0, step=data.size // h, data=data
    )


def compressed_msg(ts: Any, ns: int, img: np.ndarray, fmt: str = "png") -> Any:
    ok, buf = cv2.imencode(f".{fmt}", img)
    assert ok
    return ts.types[COMPRESSED](header=header(ts, ns), format=fmt, data=buf.ravel())


def info_msg(ts: Any, ns: int, K: np.ndarray, size: tuple[int, int], dist=(), model: str = "plumb_bob", P=None) -> Any:
    CameraInfo = ts.types[CAMERA_INFO]
    up = "K" in CameraInfo.__dataclass_fields__  # ROS 1 spells the matrices K D R P
    P = np.hstack([K, np.zeros((3, 1))]) if P is None else np.asarray(P)
    fields = {"d": np.array(dist, float), "k": K.ravel(), "r": np.eye(3).ravel(), "p": P.ravel()}
    roi = ts.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return CameraInfo(
        header=header(ts, ns),
        width=size[0],
        height=size[1],
        distortion_model=model,
        binning_x=0,
        binning_y=0,
        roi=roi,
        **{(k.upper() if up else k): v for k, v in fields.items()},
    )


def write_bag(base: Path, fmt: str, topics: dict[str, tuple[str, list[tuple[int, Any]]]]) -> Path:
    """A bag of ``topics`` (name → (message type, [(log time ns, message)])) at ``base`` (``.bag``
    for ROS 1, else a ROS 2 bag folder); the bag's path."""
    ts = typestore(fmt)
    if fmt == "ros1":
        path, writer = base.with_suffix(".bag"), Ros1Writer(base.with_suffix(".bag"))
    else:
        plugin = StoragePlugin.SQLITE3 if fmt == "db3" else StoragePlugin.MCAP
        path, writer = base, Ros2Writer(base, version=9, storage_plugin=plugin)
    with writer:
        conns = {name: writer.add_connection(name, msgtype, typestore=ts) for name, (msgtype, _) in topics.items()}
        # in log time order (stable: frames logged at the same time stay in their order)
        rows = sorted(((t, name, msg) for name, (_, msgs) in topics.items() for t, msg in msgs), key=lambda r: r[0])
        for t, name, msg in rows:
            msgtype = topics[name][0]
            data = ts.serialize_ros1(msg, msgtype) if fmt == "ros1" else ts.serialize_cdr(msg, msgtype)
            writer.write(conns[name], t, data)
    return path


def camera_bag(
    base: Path,
    fmt: str,
    frames: list[np.ndarray],
    stamps_ns: np.ndarray,
    K: np.ndarray | None = K_SMALL,
    dist=(),
    encoding: str = "mono8",
    compressed: str | None = None,
    topic: str = "/cam/image_raw",
) -> Path:
    """``frames`` on ``topic`` (header stamps ``stamps_ns``, logged 5 ms later), with a CameraInfo
    of ``K`` and ``dist`` beside it (none when K is None)."""
    ts = typestore(fmt)
    log = [int(t) + 5_000_000 for t in stamps_ns]
    if compressed:
        msgs = [(t, compressed_msg(ts, int(s), f, compressed)) for t, s, f in zip(log, stamps_ns, frames)]
        topics = {topic: (COMPRESSED, msgs)}
    else:
        topics = {topic: (IMAGE, [(t, image_msg(ts, int(s), f, encoding)) for t, s, f in zip(log, stamps_ns, frames)])}
    if K is not None:
        size = (frames[0].shape[1], frames[0].shape[0])
        info = f"{topic.rsplit('/', 1)[0]}/camera_info"
        topics[info] = (CAMERA_INFO, [(t, info_msg(ts, int(s), K, size, dist)) for t, s in zip(log, stamps_ns)])
    return write_bag(base, fmt, topics)


def noise(n: int, size=(48, 64)) -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    return [rng.integers(0, 256, size, dtype=np.uint8) for _ in range(n)]


def stamps(n: int, step_ns: int = 33_333_333) -> np.ndarray:
    return T0_NS + step_ns * np.arange(n, dtype=np.int64)


def frames_of(reader) -> list[np.ndarray]:
    return [reader.read_image(i) for i in range(len(reader))]


@pytest.mark.parametrize("fmt", FORMATS)
def test_frames_camera_and_stamps_read_back(tmp_path, fmt):
    src, t = noise(5), stamps(5)
    bag = camera_bag(tmp_path / "run", fmt, src, t)
    reader = open_input(f"bag:{bag}")
    assert isinstance(reader, BagReader) and reader.kind == "bag" and len(reader) == 5
    for got, want in zip(frames_of(reader), src):
        np.testing.assert_array_equal(got, want)
    for i in (3, 0, 4, 4, 1):  # random access: any order, any repeat
        np.testing.assert_array_equal(reader.read_image(i), src[i])
    np.testing.assert_array_equal(reader.timestamps, t * 1e-9)  # the header stamps, not the log times
    np.testing.assert_array_equal(reader.intrinsics.K, K_SMALL)
    assert (reader.intrinsics.width, reader.intrinsics.height) == (64, 48)
    assert reader.poses is None and reader.topic == "/cam/image_raw"
    assert "CameraInfo /cam/camera_info" in reader.intrinsics_from and "no lens distortion" in reader.intrinsics_from
    assert bag in reader.input_files()


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_ros2_storage_file_and_a_folder_of_ros1_bags_open_too(tmp_path, fmt):
    src = noise(3)
    bag = camera_bag(tmp_path / "run", fmt, src, stamps(3))
    # the .db3 or .mcap file of a ROS 2 bag folder; the folder holding a ROS 1 .bag
    path = (next(bag.glob("*.db3"), None) or next(bag.glob("*.mcap"))) if bag.is_dir() else bag.parent
    for got, want in zip(frames_of(open_input(f"bag:{path}")), src):
        np.testing.assert_array_equal(got, want)


def test_a_reopened_bag_is_not_scanned_again_unless_rewritten(tmp_path, monkeypatch):
    scans = []
    scan = BagReader._scan
    monkeypatch.setattr(BagReader, "_scan", lambda self, *a, **k: scans.append(1) or scan(self, *a, **k))
    src = noise(3)
    bag = camera_bag(tmp_path / "run", "ros1", src, stamps(3))
    first, again = open_input(f"bag:{bag}"), open_input(f"bag:{bag}")
    assert len(scans) == 1 and first.intrinsics == again.intrinsics
    np.testing.assert_array_equal(again.read_image(2), src[2])
    bag.unlink()
    camera_bag(tmp_path / "run", "ros1", src[:2], stamps(2))  # rewritten: another size
    assert len(open_input(f"bag:{bag}")) == 2 and len(scans) == 2


@pytest.mark.parametrize("encoding", ["bgr8", "rgb8", "mono16"])
def test_colour_and_16_bit_encodings_read_as_gray(tmp_path, encoding):
    rng = np.random.default_rng(2)
    if encoding == "mono16":
        src = [rng.integers(0, 4000, (48, 64), dtype=np.uint16) for _ in range(3)]
        src[1][0, 0] = 4095 * 2  # brighter than the first frame's 12 bits: saturates
        expected = [np.minimum(img // 16, 255).astype(np.uint8) for img in src]  # 12 bits used: >> 4
    else:
        src = [rng.integers(0, 256, (48, 64, 3), dtype=np.uint8) for _ in range(3)]
        code = cv2.COLOR_BGR2GRAY if encoding == "bgr8" else cv2.COLOR_RGB2GRAY
        expected = [cv2.cvtColor(img, code) for img in src]
    bag = camera_bag(tmp_path / "run", "db3", src, stamps(3), encoding=encoding)
    for got, want in zip(frames_of(open_input(f"bag:{bag}")), expected):
        assert got.dtype == np.uint8 and got.shape == (48, 64)
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("fmt", ["ros1", "mcap"])
@pytest.mark.parametrize("compression", ["png", "jpeg"])
def test_compressed_images(tmp_path, fmt, compression):
    src = noise(4)
    bag = camera_bag(tmp_path / "run", fmt, src, stamps(4), compressed=compression)
    reader = open_input(f"bag:{bag}")
    assert (reader.intrinsics.width, reader.intrinsics.height) == (64, 48)
    for got, img in zip(frames_of(reader), src):
        want = cv2.imdecode(cv2.imencode(f".{compression}", img)[1], cv2.IMREAD_GRAYSCALE)
        np.testing.assert_array_equal(got, want)  # png: the frame itself
        if compression == "png":
            np.testing.assert_array_equal(got, img)


def write_tum_folder(root: Path, frames: list[np.ndarray], t_ns: np.ndarray) -> Path:
    (root / "rgb").mkdir(parents=True)
    rows = []
    for t, img in zip(t_ns, frames):
        cv2.imwrite(str(root / f"rgb/{t}.png"), img)
        rows.append(f"{float(t * 1e-9)!r} rgb/{t}.png")
    (root / "rgb.txt").write_text("\n".join(rows) + "\n")
    return root


def test_camera_info_distortion_is_undone_as_a_tum_folder_undoes_it(tmp_path):
    src, t = [cv2.GaussianBlur(f, (0, 0), 1.5) for f in noise(3)], stamps(3)
    dist = (-0.12, 0.03, 0.001, -0.002, 0.0)
    reader = open_input(f"bag:{camera_bag(tmp_path / 'run', 'ros1', src, t, dist=dist)}")
    tum = open_input(f"tum:{write_tum_folder(tmp_path / 'tum', src, t)}", fx=60, fy=61, cx=32, cy=24, dist=dist)
    assert reader.intrinsics == tum.intrinsics and reader.intrinsics.fx != 60.0  # the undistorted camera
    assert "lens distortion k1 k2 p1 p2 k3 = -0.12 0.03 0.001 -0.002 0 undone" in reader.intrinsics_from
    for got, want in zip(frames_of(reader), frames_of(tum)):
        np.testing.assert_array_equal(got, want)
    assert not np.array_equal(reader.read_image(0), src[0])


def test_the_users_camera_wins_over_camera_info(tmp_path):
    bag = camera_bag(tmp_path / "run", "db3", noise(3), stamps(3), dist=(-0.1, 0, 0, 0, 0))
    reader = open_input(f"bag:{bag}", fx=70, fy=70, cx=31.5, cy=23.5)
    assert (reader.intrinsics.fx, reader.intrinsics.cx) == (70.0, 31.5)
    assert reader.intrinsics_from == "--fx/--fy/--cx/--cy; no lens distortion"
    (tmp_path / "calib.txt").write_text("65 66 32 24\n")
    assert open_input(f"bag:{bag}", calib=tmp_path / "calib.txt").intrinsics.fy == 66.0
    with pytest.raises(InputError, match="principal point|field of view|focal"):  # checked where it enters
        open_input(f"bag:{bag}", fx=60000, fy=61, cx=32, cy=24)


def test_zero_header_stamps_fall_back_to_log_times(tmp_path):
    ts, src = typestore("db3"), noise(3)
    log = [T0_NS + k * 50_000_000 for k in range(3)]
    msgs = [(t, image_msg(ts, 0, img)) for t, img in zip(log, src)]
    bag = write_bag(tmp_path / "run", "db3", {"/image": (IMAGE, msgs)})
    reader = open_input(f"bag:{bag}", fx=60, fy=61, cx=32, cy=24)
    np.testing.assert_array_equal(reader.timestamps, np.array(log) * 1e-9)


@pytest.mark.parametrize("fmt", FORMATS)
def test_frames_logged_at_the_same_time_are_told_apart(tmp_path, fmt):
    ts, src, t = typestore(fmt), noise(4), stamps(4)
    log = [T0_NS, T0_NS + 10, T0_NS + 10, T0_NS + 20]  # a recorder that logged two frames at once
    bag = write_bag(
        tmp_path / "run", fmt, {"/image": (IMAGE, [(g, image_msg(ts, int(s), f)) for g, s, f in zip(log, t, src)])}
    )
    reader = open_input(f"bag:{bag}", fx=60, fy=61, cx=32, cy=24)
    for i in (2, 1, 2, 3, 0, 1):
        np.testing.assert_array_equal(reader.read_image(i), src[i])
    np.testing.assert_array_equal(reader.timestamps, t * 1e-9)


def test_a_rectified_topic_takes_the_projection_matrix(tmp_path):
    ts, src, t = typestore("mcap"), noise(2), stamps(2)
    P = np.array([[58.0, 0, 31, 0], [0, 58.0, 23, 0], [0, 0, 1, 0]])
    info = [(int(s), info_msg(ts, int(s), K_SMALL, (64, 48), dist=(-0.2, 0.1, 0, 0, 0), P=P)) for s in t]
    images = [(int(s), image_msg(ts, int(s), f)) for s, f in zip(t, src)]
    bag = write_bag(
        tmp_path / "run", "mcap", {"/cam/image_rect": (IMAGE, images), "/cam/camera_info": (CAMERA_INFO, info)}
    )
    reader = open_input(f"bag:{bag}")
    np.testing.assert_array_equal(reader.intrinsics.K, P[:, :3])
    np.testing.assert_array_equal(reader.read_image(1), src[1])  # nothing left to undo


def test_vo_infer_on_ros1_and_ros2_bags_gives_the_image_folders_trajectory(orb_run, frames, tmp_path, capsys):
    """The done-when of the issue: the same frames as a folder (calib.txt, times.txt) and as bags."""
    images = sorted(frames.glob("*.png"))
    t = T0_NS + 100_000_000 * np.arange(len(images), dtype=np.int64)
    folder = tmp_path / "folder"
    shutil.copytree(frames, folder)
    (folder / "calib.txt").write_text(f"{FX} {FY} {CX} {CY}\n")
    (folder / "times.txt").write_text("".join(f"{float(s)!r}\n" for s in t * 1e-9))
    K = np.array([[FX, 0, CX], [0, FY, CY], [0, 0, 1]])
    src = [read_gray(p) for p in images]
    inputs = {"folder": [str(folder), "--calib", str(folder / "calib.txt")]}
    for fmt in FORMATS:
        inputs[fmt] = [f"bag:{camera_bag(tmp_path / fmt, fmt, src, t, K=K)}"]
    trajectories = {}
    for name, given in inputs.items():
        out = tmp_path / f"{name}.txt"
        rc = infer.cli(["--model", str(orb_run), "--input", *given, "--out", str(out), "--no-progress"])
        assert rc == 0, capsys.readouterr().err
        trajectories[name] = out.read_text()
    folder_traj = read_tum(tmp_path / "folder.txt")
    assert len(folder_traj.poses) == len(images) and np.ptp(folder_traj.poses[:, :3, 3]) > 0  # it moved
    for fmt in FORMATS:
        assert trajectories[fmt] == trajectories["folder"], fmt


def test_extract_features_reads_a_bag_source(tmp_path, capsys):
    n = 4
    src = [read_gray(p) for p in sorted(write_frames(tmp_path / "frames", n).glob("*.png"))]
    K = np.array([[FX, 0, CX], [0, FY, CY], [0, 0, 1]])
    bag = camera_bag(tmp_path / "drive", "ros1", src, stamps(n, 100_000_000), K=K, compressed="png")
    out = tmp_path / "ds"
    argv = ["--source", f"bag:{bag}", "--topic", "/cam/image_raw", "--scenario", "dash", "--preset", "orb"]
    assert extract_features.cli([*argv, "--workers", "1", "--no-progress", "--out", str(out)]) == 0, capsys.readouterr()
    (entry,) = read_manifest(out)["sequences"]
    assert (entry["sequence"], entry["kind"], entry["n_pairs"], entry["intrinsics"]["fx"]) == (
        "drive",
        "bag",
        n - 1,
        FX,
    )
    job = tmp_path / "job.yaml"
    job.write_text(f"preset: orb\nsources:\n  - {{source: 'bag:{bag}', scenario: dash, topic: /cam/image_raw}}\n")
    assert (
        extract_features.cli(["--config", str(job), "--workers", "1", "--no-progress", "--out", str(tmp_path / "j")])
        == 0
    )
    rc = extract_features.cli(
        ["--source", f"folder:{tmp_path / 'frames'}", "--topic", "/x", "--out", str(tmp_path / "o")]
    )
    one_line_error(capsys, rc, "--topic: no --source takes it")
    job.write_text(f"sources:\n  - {{source: 'folder:{tmp_path / 'frames'}', scenario: d, topic: /cam/image_raw}}\n")
    rc = extract_features.cli(["--config", str(job), "--out", str(tmp_path / "o")])
    one_line_error(capsys, rc, "topic is for bag: sources")


# -- bad input: one line, naming the bag and what was expected ------------------------------------


def _two_cameras(tmp_path: Path) -> Path:
    ts, t = typestore("ros1"), stamps(2)
    msgs = [(int(s), image_msg(ts, int(s), f)) for s, f in zip(t, noise(2))]
    return write_bag(tmp_path / "two", "ros1", {"/cam/image_raw": (IMAGE, msgs), "/left/image_raw": (IMAGE, msgs)})


def _text_bag(tmp_path: Path) -> Path:
    (tmp_path / "text.bag").write_text("not a bag\n")
    return tmp_path / "text.bag"


def _truncated(tmp_path: Path) -> Path:
    ok = camera_bag(tmp_path / "ok", "ros1", noise(3), stamps(3))
    (tmp_path / "truncated.bag").write_bytes(ok.read_bytes()[: ok.stat().st_size // 2])
    return tmp_path / "truncated.bag"


def _images(tmp_path: Path, msgs: list, info: list | None = None) -> Path:
    """A ROS 2 bag of image messages ``msgs`` on /cam/image_raw (and CameraInfo ``info`` beside them)."""
    topics = {"/cam/image_raw": (IMAGE, msgs)}
    if info is not None:
        topics["/cam/camera_info"] = (CAMERA_INFO, info)
    return write_bag(tmp_path / "bad", "db3", topics)


_TS2 = typestore("db3")
#: each bad bag, written when its case runs
BAD_BAGS = {
    "text": _text_bag,
    "suffix": lambda p: (p / "notes.txt").write_text("hello\n") and p / "notes.txt",
    "folder": lambda p: (p / "empty").mkdir() or p / "empty",
    "truncated": _truncated,
    "no_images": lambda p: write_bag(
        p / "info", "db3", {"/cam/camera_info": (CAMERA_INFO, [(T0_NS, info_msg(_TS2, T0_NS, K_SMALL, (64, 48)))])}
    ),
    "empty": lambda p: _images(p, []),
    "encoding": lambda p: _images(p, [(T0_NS, image_msg(_TS2, T0_NS, noise(1)[0], "32FC1"))]),
    "backwards": lambda p: _images(
        p, [(T0_NS + k, image_msg(_TS2, T0_NS + 10**6 * (2 - k), f)) for k, f in enumerate(noise(3))]
    ),
    "uncalibrated": lambda p: _images(
        p, [(T0_NS, image_msg(_TS2, T0_NS, noise(1)[0]))], [(T0_NS, info_msg(_TS2, T0_NS, np.zeros((3, 3)), (64, 48)))]
    ),
    "no_camera": lambda p: camera_bag(p / "nocam", "mcap", noise(2), stamps(2), K=None),
    "two": _two_cameras,
}


@pytest.mark.parametrize(
    "case, options, needle",
    [
        ("text", {}, "text.bag: cannot be read as a ROS bag (damaged, truncated, or not a bag): File magic is invalid"),
        ("suffix", {}, "notes.txt: not a ROS bag: expected a ROS 1 .bag file, a ROS 2 .db3 or .mcap file"),
        ("folder", {}, "empty: not a ROS bag"),
        ("truncated", {}, "truncated.bag: cannot be read as a ROS bag (damaged, truncated"),
        ("no_images", {}, "no image topics (sensor_msgs/Image or CompressedImage); topics: /cam/camera_info"),
        ("empty", {}, "topic /cam/image_raw holds no messages"),
        ("encoding", {}, "topic /cam/image_raw: unsupported image encoding '32FC1' (frame 0); expected mono8"),
        ("backwards", {}, "topic /cam/image_raw: header stamps (ns) must increase: timestamp"),
        ("uncalibrated", {}, "(CameraInfo /cam/camera_info): no calibration (fx=0 fy=0"),
        ("no_camera", {}, "no intrinsics: topic /cam/image_raw has no CameraInfo on /cam/camera_info; pass --calib"),
        ("two", {}, "2 image topics: pass --topic, one of: /cam/image_raw, /left/image_raw"),
        (
            "two",
            {"topic": "/left/imag"},
            "no topic '/left/imag' (did you mean '/left/image_raw'?); image topics: /left/image_raw, /cam/image_raw",
        ),
        ("two", {"topic": "/cam/camera_info"}, "no topic '/cam/camera_info'"),
        ("no_images", {"topic": "/cam/camera_info"}, "no image topics"),
    ],
)
def test_bad_bags_are_one_line(tmp_path, case, options, needle):
    path = BAD_BAGS[case](tmp_path)
    with pytest.raises(InputError) as exc:
        reader = open_input(f"bag:{path}", **options)
        _ = reader.intrinsics
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg and str(path) in msg, msg


def test_a_non_image_topic_is_named_for_what_it_is(tmp_path):
    ts, t = typestore("ros1"), stamps(2)
    images = [(int(s), image_msg(ts, int(s), f)) for s, f in zip(t, noise(2))]
    info = [(int(s), info_msg(ts, int(s), K_SMALL, (64, 48))) for s in t]
    bag = write_bag(
        tmp_path / "run", "ros1", {"/cam/image_raw": (IMAGE, images), "/cam/camera_info": (CAMERA_INFO, info)}
    )
    with pytest.raises(
        InputError,
        match="--topic /cam/camera_info is a sensor_msgs/msg/CameraInfo, not an image topic; "
        "image topics: /cam/image_raw",
    ):
        open_input(f"bag:{bag}", topic="/cam/camera_info")


def test_options_a_bag_does_not_take_are_refused(tmp_path):
    bag = camera_bag(tmp_path / "run", "ros1", noise(2), stamps(2))
    with pytest.raises(ConfigError, match="bag: sources bring their own timestamps"):
        open_input(f"bag:{bag}", fps=10.0)
    frames = write_frames(tmp_path / "frames", 2)
    with pytest.raises(ConfigError, match="--topic is for bag: sources"):
        open_input(frames, fx=FX, fy=FY, cx=CX, cy=CY, topic="/cam/image_raw")
    assert isinstance(open_input(bag), BagReader)  # a bare .bag path is a bag, not a video


def test_vo_infer_refuses_a_bag_in_one_line(orb_run, tmp_path, capsys):
    bag = _two_cameras(tmp_path)
    argv = ["--model", str(orb_run), "--input", f"bag:{bag}", "--out", str(tmp_path / "t.txt")]
    one_line_error(capsys, infer.cli(argv), "pass --topic, one of: /cam/image_raw, /left/image_raw")
    one_line_error(capsys, infer.cli([*argv, "--topic", "/left/image_raw"]), "no intrinsics: topic /left/image_raw")
