"""VideoReader on a tiny MJPG .avi written with cv2.VideoWriter."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from pairvo.core.errors import FrameReadError, InputError
from pairvo.pipelines.readers import CameraIntrinsics, VideoReader

W, H, N, FPS = 64, 48, 12, 15.0
K = CameraIntrinsics(50, 50, 32, 24, W, H)


def write_video(path: Path, n: int = N, fps: float = FPS) -> Path:
    """Frame i is uniform grey 20 * i, so each frame can be told apart after JPEG."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (W, H), isColor=True)
    assert writer.isOpened(), "MJPG/avi writer unavailable"
    for i in range(n):
        writer.write(np.full((H, W, 3), 20 * i, np.uint8))
    writer.release()
    return path


class CountingCapture:
    """Wraps a cv2.VideoCapture and counts seeks."""

    def __init__(self, cap):
        self.cap, self.seeks = cap, 0

    def set(self, *args):
        self.seeks += 1
        return self.cap.set(*args)

    def __getattr__(self, name):
        return getattr(self.cap, name)


@pytest.fixture(scope="module")
def video(tmp_path_factory) -> Path:
    return write_video(tmp_path_factory.mktemp("video") / "clip.avi")


def test_length_timestamps_and_frames(video):
    r = VideoReader(video, K)
    assert len(r) == N and r.fps == FPS and r.speeds is None
    np.testing.assert_allclose(r.timestamps, np.arange(N) / FPS)
    for i in range(N):
        img = r.read_image(i)
        assert img.shape == (H, W) and img.dtype == np.uint8
        assert abs(float(img.mean()) - 20 * i) < 3
    assert VideoReader(video, K, fps=30).timestamps[1] == pytest.approx(1 / 30)


def test_sequential_reads_do_not_seek_but_backwards_does(video):
    r = VideoReader(video, K)
    first = [r.read_image(i) for i in range(4)]
    r._cap = counting = CountingCapture(r._cap)
    for i in range(4, 8):
        r.read_image(i)
    r.read_image(10)  # small forward gap: grabbed, not sought
    assert counting.seeks == 0
    np.testing.assert_array_equal(r.read_image(2), first[2])
    assert counting.seeks == 1
    np.testing.assert_array_equal(r.read_image(3), first[3])
    assert counting.seeks == 1
    with pytest.raises(IndexError):
        r.read_image(N)


def test_intrinsics_required_or_from_calib(video, tmp_path):
    with pytest.raises(InputError, match="--calib FILE or --fx --fy --cx --cy"):
        VideoReader(video, None)
    calib = tmp_path / "calib.txt"
    calib.write_text("60 61 31.5 23.5\n")
    k = VideoReader(video, calib).intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (60, 61, 31.5, 23.5, W, H)
    with pytest.raises(InputError, match="intrinsics are for 640x480 images but the video is 64x48"):
        VideoReader(video, CameraIntrinsics(500, 500, 320, 240, 640, 480))


def test_speed_labels(tmp_path):
    video = write_video(tmp_path / "train.avi")
    labels = tmp_path / "train.txt"
    labels.write_text("".join(f"{0.5 * i}\n" for i in range(N)))
    r = VideoReader(video, K)  # comma.ai layout: train.txt beside train.avi is picked up
    np.testing.assert_allclose(r.speeds, 0.5 * np.arange(N))
    assert r.read_frame(4).speed == 2.0
    assert VideoReader(video, K, speeds=False).speeds is None
    other = tmp_path / "speeds.txt"
    other.write_text("1\n" * (N - 1))
    with pytest.raises(InputError, match=rf"speeds\.txt: speeds\.txt has {N - 1} speed labels for {N} video frames"):
        VideoReader(video, K, speeds=other)
    other.write_text("1\n2 3\n")
    with pytest.raises(InputError, match=r"speeds\.txt:2: expected one speed"):
        VideoReader(video, K, speeds=other)


def test_unreadable_video(tmp_path):
    bad = tmp_path / "bad.avi"
    bad.write_bytes(b"\x00not a video" * 100)
    with pytest.raises(InputError, match="bad.avi"):
        VideoReader(bad, K)
    with pytest.raises(InputError, match="does not exist"):
        VideoReader(tmp_path / "missing.mp4", K)


def test_frame_that_cannot_be_decoded(tmp_path):
    video = write_video(tmp_path / "clip.avi")
    r = VideoReader(video, K)
    data = video.read_bytes()
    video.write_bytes(data[: int(len(data) * 0.8)])  # truncated after construction counted the frames
    assert r.read_image(0).shape == (H, W)
    with pytest.raises(FrameReadError, match=r"clip\.avi: frame 11 cannot be decoded"):
        r.read_image(11)
    assert abs(float(r.read_image(1).mean()) - 20) < 3  # the capture reopens after a failure
    video.write_bytes(b"garbage")
    r.close()
    with pytest.raises(FrameReadError, match="cannot open"):
        r.read_image(0)
