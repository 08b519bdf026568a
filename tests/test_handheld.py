"""A camera carried by hand (the real TUM RGB-D fr1/xyz motion, rendered along a park path: 1 cm and
0.5° a frame at 30 Hz) through the shipped ``all`` model: it turns as the hand turned it and walks no
phantom path. Before the road cue bounded every ``ok`` step (``pairvo.models.motion_rules``) the
network's free step there walked 2.24 m against a true 1.05 m (``benchmarks/README.md``)."""

from __future__ import annotations

import pytest

from benchmarks.bench_motion_cases import score_case, stream_case
from benchmarks.render_motion_cases import render_cases


@pytest.mark.shared_data
def test_a_handheld_camera_turns_and_walks_no_phantom_path(shared_data, tmp_path):
    assert (shared_data / "trajectories" / "freiburg1_xyz-groundtruth.txt").is_file()
    folder = render_cases(tmp_path, 100, ["handheld"])["handheld"]
    status, est, gt, stamps, network = stream_case(folder)
    scores = score_case(est, gt, stamps, network)
    assert scores["rotation_rpe_deg"]["rmse"] < 0.1, scores
    path = scores["path_m"]
    assert 0.9 < path["true"] < 1.2 and path["network"] > 5 * path["true"], path  # the network alone walks
    assert path["estimated"] <= path["true"], (path, status)
