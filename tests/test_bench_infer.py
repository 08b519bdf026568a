"""benchmarks/bench_infer.py's bare OpenCV baseline: it really matches and poses the frames it times."""

from __future__ import annotations

import pytest
from infer_helpers import folder_reader

from benchmarks.bench_infer import RENDER_CAMERA, bare_opencv
from pairvo.features.preset import load_feature_preset
from pairvo.models.session import resize_factor


@pytest.mark.parametrize("preset", ["orb", "sift"])
def test_the_bare_pipeline_poses_every_pair(frames, preset):
    conf, _ = load_feature_preset(preset)
    reader = folder_reader(frames)
    fps, stage_ms, posed = bare_opencv(reader, conf)
    assert posed == len(reader) - 1 == 9
    assert fps > 0 and set(stage_ms) == {"read", "detect", "match", "essential"}
    assert all(v > 0 for v in stage_ms.values())


def test_the_clip_meets_the_model_at_an_exact_half():
    assert resize_factor(1226, int(RENDER_CAMERA["width"])) == 0.5  # KITTI 06's 1226 px → 613 px, no resampling blur


def test_the_baseline_summary_pools_the_runs_before_and_after():
    from benchmarks.bench_infer import baseline_summary

    def run(fps):
        bare = [2 * f for f in fps]
        return {"sift/onnx": {"fps_runs": fps, "bare_opencv_fps_runs": bare, "stage_median_ms": {"detect": fps[0]}}}

    today = {"sift/onnx": {"fps": 13.75, "bare_opencv_fps": 27.5}}
    out = baseline_summary("abc123", [run([10.0, 12.0]), run([11.0, 13.0])], today)
    cell = out["sift/onnx"]
    assert out["revision"] == "abc123" and cell["baseline_fps_runs"] == [10.0, 12.0, 11.0, 13.0]
    assert cell["baseline_fps"] == 11.5 and cell["fps_ratio"] == 13.75 / 11.5
    assert cell["baseline_stage_median_ms"] == {"detect": 10.5}
    assert cell["baseline_bare_opencv_fps"] == 23.0 and cell["fps_over_bare_ratio"] == pytest.approx(1.0)
