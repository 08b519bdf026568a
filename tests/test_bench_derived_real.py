"""benchmarks/bench_derived_real.py: the real clip made into footage of other kinds; any source scored as a clip."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.bench_derived_real import ROOT, STAND_AT, STAND_FRAMES, _gt, derive
from pairvo.pipelines.corpus.ship import stream_real_clip, stream_scored
from pairvo.pipelines.readers import KittiReader, open_input
from pairvo.pipelines.report.derived import write_kitti_layout

pytestmark = pytest.mark.shared_data


@pytest.fixture(scope="module")
def short_clip(shared_data, tmp_path_factory):
    """The first 8 frames of the real 06 clip, written back in KITTI's layout."""
    src = KittiReader(shared_data / "kitti" / "06-clip")
    frames = [src.read_image(i) for i in range(8)]
    out = tmp_path_factory.mktemp("short") / "06"
    return write_kitti_layout(out, frames, src.intrinsics.K, src.timestamps[:8], np.asarray(src.poses)[:8])


def test_the_layout_written_reads_back_as_the_clip(shared_data, short_clip):
    src, back = KittiReader(shared_data / "kitti" / "06-clip"), KittiReader(short_clip)
    assert len(back) == 8 and back.intrinsics == src.intrinsics
    assert np.array_equal(back.read_image(7), src.read_image(7))
    assert np.allclose(back.timestamps, src.timestamps[:8]) and np.allclose(back.poses, src.poses[:8], atol=1e-8)


def test_each_kind_of_footage_is_what_it_says(short_clip, tmp_path):
    src = KittiReader(short_clip)
    crop = KittiReader(derive(short_clip, "crop_16x9", tmp_path / "crop"))
    H = src.intrinsics.height
    assert crop.intrinsics.width == round(H * 16 / 9) and crop.intrinsics.height == H
    x0 = (src.intrinsics.width - crop.intrinsics.width) // 2
    assert crop.intrinsics.cx == pytest.approx(src.intrinsics.cx - x0)  # the camera matrix moved with the cut
    assert np.array_equal(crop.read_image(3), src.read_image(3)[:, x0 : x0 + crop.intrinsics.width])
    jpeg = KittiReader(derive(short_clip, "jpeg_q25", tmp_path / "jpeg"))
    assert not np.array_equal(jpeg.read_image(0), src.read_image(0)) and jpeg.intrinsics == src.intrinsics
    drop = KittiReader(derive(short_clip, "dropped_30pct", tmp_path / "drop"))
    assert len(drop) == 2 + int(0.7 * 6) and np.array_equal(drop.read_image(0), src.read_image(0))
    assert np.all(np.diff(drop.timestamps) > 0)


def test_the_stop_holds_the_frame_and_the_ground_truth(shared_data, tmp_path):
    clip = shared_data / "kitti" / "06-clip"
    stop = derive(clip, "standstill", tmp_path / "stop")
    gt, n = _gt(stop), len(KittiReader(clip))
    assert len(gt) == n + STAND_FRAMES
    held = slice(STAND_AT, STAND_AT + STAND_FRAMES + 1)
    assert np.allclose(gt[held], gt[STAND_AT])  # the camera stands over the held frames
    assert np.allclose(gt[STAND_AT + STAND_FRAMES + 1], KittiReader(clip).poses[STAND_AT + 1])
    reader = KittiReader(stop)
    assert not np.array_equal(reader.read_image(STAND_AT), reader.read_image(STAND_AT + 1))  # fresh noise


def test_any_source_is_scored_as_a_clip_is(short_clip, tmp_path):
    folder = ROOT / "models" / "pretrained" / "all"
    gt = _gt(short_clip)
    figures, est = stream_scored(folder, open_input(f"kitti:{short_clip}"), gt, 1.65)
    assert figures == stream_real_clip(folder, short_clip, 1.0, 1.65)
    assert est.shape == gt.shape and np.allclose(est[0], gt[0]) and figures["status"] == {"ok": 7}
    assert np.isfinite(figures["drift_pct"])
