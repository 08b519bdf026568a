"""KittiReader on the real clip in ../shared/data and on small layouts written in tmp_path."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

import pairvo.pipelines.readers.base as base
from pairvo.core.errors import FrameReadError, InputError
from pairvo.core.trajectory_io import write_kitti
from pairvo.pipelines.readers import KittiReader

P0 = "7.070912e+02 0 6.018873e+02 0 0 7.070912e+02 1.831104e+02 0 0 0 1 0"


def make_sequence(
    seq: Path,
    n: int = 5,
    n_poses: int | None = None,
    n_times: int | None = None,
    calib: str | None = f"P0: {P0}\nP1: {P0}\n",
    poses_beside: bool = True,
) -> Path:
    """A KITTI sequence folder with ``n`` 20x10 images; poses/times counts can differ."""
    (seq / "image_0").mkdir(parents=True)
    rng = np.random.default_rng(0)
    for i in range(n):
        cv2.imwrite(str(seq / "image_0" / f"{i:06d}.png"), rng.integers(0, 255, (10, 20), dtype=np.uint8))
    if calib is not None:
        (seq / "calib.txt").write_text(calib)
    (seq / "times.txt").write_text("".join(f"{0.1 * i:.6e}\n" for i in range(n if n_times is None else n_times)))
    poses = np.tile(np.eye(4), (n if n_poses is None else n_poses, 1, 1))
    poses[:, 2, 3] = np.arange(len(poses))
    write_kitti(seq / "poses.txt" if poses_beside else seq.parent.parent / "poses" / f"{seq.name}.txt", poses)
    return seq


@pytest.mark.shared_data
def test_real_clip(shared_data, monkeypatch):
    decodes = []
    real_imdecode = cv2.imdecode
    monkeypatch.setattr(base.cv2, "imdecode", lambda *a: decodes.append(1) or real_imdecode(*a))
    r = KittiReader(shared_data / "kitti" / "06-clip")
    assert decodes == []  # construction reads text files only
    assert len(r) == 51
    k = r.intrinsics
    assert (k.width, k.height) == (1226, 370)
    assert k.fx == pytest.approx(707.0912) and k.cy == pytest.approx(183.1104)
    _ = r.intrinsics  # a second read decodes nothing more
    assert len(decodes) == 1  # the size is read once, from the first image
    assert r.poses.shape == (51, 4, 4)
    np.testing.assert_allclose(r.poses[0], np.eye(4), atol=1e-6)
    assert np.all(np.diff(r.timestamps) > 0)
    assert r.timestamps[-1] == pytest.approx(5.0, abs=0.3)  # 10 Hz
    img = r.read_image(50)
    assert img.shape == (370, 1226) and img.dtype == np.uint8
    frame = r.read_frame(3)
    np.testing.assert_array_equal(frame.pose, r.poses[3])


def test_dataset_root_and_poses_folder(tmp_path):
    seq = make_sequence(tmp_path / "sequences" / "03", poses_beside=False)
    for r in (KittiReader(tmp_path, 3), KittiReader(tmp_path, "03"), KittiReader(seq)):
        assert len(r) == 5
        assert r.poses_path == tmp_path / "poses" / "03.txt"
        np.testing.assert_allclose(r.poses[:, 2, 3], np.arange(5))
        assert (r.intrinsics.width, r.intrinsics.height) == (20, 10)
        assert r.intrinsics.fx == pytest.approx(707.0912)


def test_no_ground_truth_and_no_times(tmp_path):
    seq = make_sequence(tmp_path / "07")
    (seq / "poses.txt").unlink()
    (seq / "times.txt").unlink()
    r = KittiReader(seq)
    assert r.poses is None
    np.testing.assert_allclose(r.timestamps, np.arange(5) / 10)
    assert r.read_frame(0).pose is None


def test_poses_count_mismatch_names_file(tmp_path):
    with pytest.raises(InputError, match=r"poses\.txt.*poses\.txt has 6 poses for 5 images"):
        KittiReader(make_sequence(tmp_path / "00", n_poses=6))


def test_a_short_ground_truth_covers_the_first_frames(tmp_path, caplog):
    """Inference needs no ground truth (issue 12): a shorter poses.txt is warned about, not refused."""
    caplog.set_level("WARNING", logger="pairvo")
    reader = KittiReader(make_sequence(tmp_path / "00", n_poses=4))
    assert np.isfinite(reader.poses[:4]).all() and np.isnan(reader.poses[4]).all()
    assert reader.read_frame(4).pose is None and reader.read_frame(3).pose is not None
    assert "poses.txt: 4 poses for 5 images" in caplog.text


def test_times_count_mismatch(tmp_path):
    with pytest.raises(InputError, match=r"times\.txt.*6 timestamps for 5 images"):
        KittiReader(make_sequence(tmp_path / "00", n_times=6))


@pytest.mark.parametrize(
    "calib, match",
    [
        (None, r"calib\.txt: missing calibration"),
        (f"P1: {P0}\n", r"no 'P0:' line"),
        ("P0: 1 2 3\n", r"calib\.txt:1: expected 12 numbers after 'P0:'"),
        ("\nP0: 707 0 601 0 0 707 183 x 0 0 1 0\n", r"calib\.txt:2: expected a number, got 'x'"),
        ("1 2 3 4 5\n", r"calib\.txt:1: expected a 3x4 projection"),
    ],
)
def test_bad_calibration(tmp_path, calib, match):
    with pytest.raises(InputError, match=match):
        KittiReader(make_sequence(tmp_path / "00", calib=calib))


def test_keyless_calibration(tmp_path):
    r = KittiReader(make_sequence(tmp_path / "00", calib=f"{P0}\n{P0}\n"))
    assert r.intrinsics.cx == pytest.approx(601.8873)


def test_missing_and_empty_image_folder(tmp_path):
    seq = make_sequence(tmp_path / "00")
    for p in (seq / "image_0").iterdir():
        p.unlink()
    with pytest.raises(InputError, match=r"image_0: no images"):
        KittiReader(seq)
    (seq / "image_0").rmdir()
    with pytest.raises(InputError, match=r"image_0: missing image folder"):
        KittiReader(seq)
    with pytest.raises(InputError, match="does not exist"):
        KittiReader(tmp_path / "nope")


def test_truncated_image_raises_frame_read_error(tmp_path):
    seq = make_sequence(tmp_path / "00")
    png = seq / "image_0" / "000002.png"
    png.write_bytes(png.read_bytes()[:30])
    r = KittiReader(seq)
    assert r.read_image(1).shape == (10, 20)
    with pytest.raises(FrameReadError, match="000002.png"):
        r.read_image(2)


def test_a_dangling_image_symlink_keeps_times_paired_with_the_images(tmp_path):
    # issue 24: the dangling frame was dropped, so 5 times met 4 images; it stays, unreadable
    seq = make_sequence(tmp_path / "00", n=5)
    (seq / "image_0" / "000002.png").unlink()
    (seq / "image_0" / "000002.png").symlink_to(tmp_path / "nowhere.png")
    reader = KittiReader(seq)
    assert len(reader) == 5 and reader.image_paths[2].name == "000002.png"
    image, why, _ = reader.try_read_image(2)
    assert image is None and "symlink to a missing file" in why
    assert reader.read_image(3).shape == (10, 20)
