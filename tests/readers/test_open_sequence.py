"""open_sequence(kind:PATH), open_input (what a user names), SourceKind and the calibration helpers
shared by the CLIs."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pairvo.core.errors import ConfigError, InputError
from pairvo.pipelines.readers import (
    CameraIntrinsics,
    ImageFolderReader,
    KittiReader,
    SourceKind,
    VideoReader,
    intrinsics_from_args,
    load_intrinsics,
    open_input,
    open_sequence,
    split_source,
)


@pytest.fixture
def kitti_seq(tmp_path):
    seq = tmp_path / "sequences" / "04"
    (seq / "image_0").mkdir(parents=True)
    for i in range(3):
        cv2.imwrite(str(seq / "image_0" / f"{i:06d}.png"), np.zeros((8, 16), np.uint8))
    (seq / "calib.txt").write_text("P0: 10 0 8 0 0 10 4 0 0 0 1 0\n")
    return seq


def test_kinds():
    assert [k.value for k in SourceKind] == ["kitti", "tum", "euroc", "airsim", "video", "folder", "synthetic", "bag"]
    assert SourceKind("video") is SourceKind.VIDEO and SourceKind.KITTI == "kitti"


def test_kitti_and_synthetic(kitti_seq):
    r = open_sequence(f"kitti:{kitti_seq}")
    assert isinstance(r, KittiReader) and len(r) == 3 and r.kind == "kitti"
    s = open_sequence(f"synthetic:{kitti_seq}")
    assert isinstance(s, KittiReader) and s.kind == "synthetic"
    assert KittiReader.kind == "kitti"  # the instance is relabelled, not the class
    assert len(open_sequence(f"KITTI:{kitti_seq.parent.parent}", sequence=4)) == 3


@pytest.mark.shared_data
def test_real_clip(shared_data):
    r = open_sequence(f"kitti:{shared_data / 'kitti' / '06-clip'}")
    assert len(r) == 51 and r.poses.shape == (51, 4, 4)


def test_kwargs_reach_the_reader(tmp_path, kitti_seq):
    k = CameraIntrinsics(10, 10, 8, 4, 16, 8)
    r = open_sequence(f"folder:{kitti_seq / 'image_0'}", intrinsics=k, fps=5.0)
    assert isinstance(r, ImageFolderReader) and r.timestamps[1] == pytest.approx(0.2)
    video = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (16, 8))
    for _ in range(3):
        w.write(np.zeros((8, 16, 3), np.uint8))
    w.release()
    v = open_sequence(f"video:{video}", intrinsics=k)
    assert isinstance(v, VideoReader) and len(v) == 3


@pytest.mark.parametrize(
    "spec, match",
    [
        ("lidar:/x", "unknown source kind 'lidar'.*kitti, tum, euroc, airsim, video, folder, synthetic"),
        ("/data/sequences/06", "expected KIND:PATH"),
        ("kitti:", "expected KIND:PATH"),
        ("kitti:/definitely/not/here", r"/definitely/not/here: does not exist"),
    ],
)
def test_bad_specs(spec, match):
    with pytest.raises(InputError, match=match):
        open_sequence(spec)


def test_split_source():
    assert split_source("kitti:/data/06") == (SourceKind.KITTI, "/data/06")
    assert split_source("KITTI:/data/06") == (SourceKind.KITTI, "/data/06")
    assert split_source("/data/clip.mp4") == (None, "/data/clip.mp4")
    assert split_source("lidar:/x") == (None, "lidar:/x")  # not a kind: a bare path
    assert split_source("kitti") == (None, "kitti")  # a folder named like a kind


def test_open_input_takes_specs_and_bare_paths(kitti_seq):
    r = open_input(f"kitti:{kitti_seq}")
    assert isinstance(r, KittiReader) and r.kind == "kitti" and len(r) == 3
    f = open_input(kitti_seq / "image_0", fx=10, fy=10, cx=8, cy=4, fps=5.0)
    assert isinstance(f, ImageFolderReader) and f.kind == "folder" and f.timestamps[1] == pytest.approx(0.2)
    assert f.intrinsics == CameraIntrinsics(10, 10, 8, 4, 16, 8)
    with pytest.raises(InputError, match="input does not exist: expected a video file, an image folder"):
        open_input(kitti_seq / "nothing")
    with pytest.raises(ConfigError, match="kitti: sources bring their own timestamps and ground truth"):
        open_input(f"kitti:{kitti_seq}", fps=5.0)


def test_open_input_finds_a_kitti_layout(tmp_path, kitti_seq):
    """A bare sequence folder (image_0/ + calib.txt) is read as kitti:; an image folder without a
    camera takes the calib.txt beside or above it, and without one it is refused."""
    seq = open_input(kitti_seq)
    assert isinstance(seq, KittiReader) and seq.kind == "kitti" and len(seq) == 3
    with pytest.raises(InputError, match="incomplete intrinsics: also pass --fy --cx --cy"):
        open_input(kitti_seq, fx=10)
    above = open_input(kitti_seq / "image_0")
    assert isinstance(above, ImageFolderReader) and above.intrinsics == CameraIntrinsics(10, 10, 8, 4, 16, 8)
    assert above.timestamps[1] == pytest.approx(0.1)
    given = open_input(kitti_seq / "image_0", fx=20, fy=20, cx=8, cy=4)  # the user's camera wins
    assert given.intrinsics.fx == 20
    bare = tmp_path / "bare"
    bare.mkdir()
    for i in range(2):
        cv2.imwrite(str(bare / f"{i}.png"), np.zeros((8, 16), np.uint8))
    with pytest.raises(InputError, match="needs camera intrinsics: .* or put a calib.txt beside the images"):
        open_input(bare)
    (bare / "calib.txt").write_text("12 0 8 0 12 4 0 0 1\n")
    assert open_input(bare).intrinsics == CameraIntrinsics(12, 12, 8, 4, 16, 8)
    (kitti_seq / "calib.txt").write_text("not a calibration\n")
    with pytest.raises(InputError, match="calib.txt"):
        _ = open_input(kitti_seq / "image_0").intrinsics


@pytest.mark.parametrize(
    "text, expected",
    [
        ("P0: 700 0 600 0 0 710 180 0 0 0 1 0\n", (700, 710, 600, 180)),
        ("700 0 600 0 0 710 180 0 0 0 1 0\n700 0 600 -380 0 710 180 0 0 0 1 0\n", (700, 710, 600, 180)),
        ("700, 0, 600, 0, 710, 180, 0, 0, 1\n", (700, 710, 600, 180)),
        ("# fx fy cx cy\n700 710 600 180\n", (700, 710, 600, 180)),
    ],
)
def test_load_intrinsics(tmp_path, text, expected):
    calib = tmp_path / "calib.txt"
    calib.write_text(text)
    k = load_intrinsics(calib, 1200, 370)
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (*expected, 1200, 370)


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "empty calibration file"),
        ("1 2 3\n", r"calib\.txt:1: expected a KITTI 'P0:' line"),
        ("700 0 600\n0 710 180\n1 0 1\n", "last row 0 0 1"),
        ("-700 710 600 180\n", "focal lengths must be positive"),
    ],
)
def test_load_intrinsics_errors(tmp_path, text, match):
    calib = tmp_path / "calib.txt"
    calib.write_text(text)
    with pytest.raises(InputError, match=match):
        load_intrinsics(calib, 10, 10)


def test_intrinsics_from_args(tmp_path):
    assert intrinsics_from_args(width=64, height=48) is None
    k = intrinsics_from_args(fx=50, fy=51, cx=32, cy=24, width=64, height=48)
    assert k == CameraIntrinsics(50, 51, 32, 24, 64, 48)
    calib = tmp_path / "c.txt"
    calib.write_text("50 51 32 24\n")
    assert intrinsics_from_args(calib, width=64, height=48) == k
    with pytest.raises(InputError, match="also pass --cx --cy"):
        intrinsics_from_args(fx=50, fy=51, width=64, height=48)
    with pytest.raises(InputError, match="not both"):
        intrinsics_from_args(calib, fx=50, width=64, height=48)
    with pytest.raises(InputError, match="fx, fy > 0"):
        intrinsics_from_args(fx=0, fy=51, cx=32, cy=24, width=64, height=48)


def test_a_camera_given_wins_over_a_kitti_folders_calib(kitti_seq):
    """A folder in KITTI's layout takes the user's camera over its calib.txt (one's own images
    in that layout, a calib.txt of another camera), checked on the image, its distortion undone;
    its times.txt and poses.txt stay its own."""
    (kitti_seq / "times.txt").write_text("0.0\n0.25\n0.5\n")
    own = open_input(kitti_seq)
    assert own.intrinsics == CameraIntrinsics(10, 10, 8, 4, 16, 8) and own.intrinsics_from is None
    given = open_input(kitti_seq, fx=12, fy=12, cx=7, cy=3)
    assert isinstance(given, KittiReader) and given.intrinsics == CameraIntrinsics(12, 12, 7, 3, 16, 8)
    assert given.timestamps[1] == pytest.approx(0.25) and "--fx/--fy/--cx/--cy" in given.intrinsics_from
    calib = kitti_seq.parent / "mine.txt"
    calib.write_text("14 14 8 4\n")
    mine = open_input(f"kitti:{kitti_seq}", calib=calib)
    assert mine.intrinsics.fx == 14 and calib in mine.input_files()  # no output may overwrite it
    (kitti_seq / "calib.txt").write_text("not a calibration\n")  # not read when a camera is given
    bent = open_input(kitti_seq, fx=12, fy=12, cx=8, cy=4, dist="-0.2,0,0,0")
    img = np.zeros((8, 16), np.uint8)
    img[:, ::2] = 255
    cv2.imwrite(str(kitti_seq / "image_0" / "000000.png"), img)
    out = bent.read_image(0)
    assert out.shape == (8, 16) and not np.array_equal(out, img)  # undistorted
    assert "lens distortion k1 k2 p1 p2 = -0.2 0 0 0 undone" in bent.intrinsics_from
    with pytest.raises(InputError, match="mine.txt"):
        calib.write_text("14 14 80 4\n")  # principal point off the 16x8 image
        _ = open_input(kitti_seq, calib=calib).intrinsics
