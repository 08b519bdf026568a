"""vo-infer on footage with the camera's own car in view: the run says so and keeps it out of the road cue."""

from __future__ import annotations

import json

import pytest

from pairvo.features.body_mask import MIN_MOVING
from pairvo.pipelines.infer import cli
from pairvo.pipelines.report.derived import BonnetOverlay, write_kitti_variant


def _run(clip, out, capsys) -> tuple[str, dict]:
    rc = cli(["--model", "all", "--backend", "onnx", "--input", f"kitti:{clip}", "--out", str(out), "--no-progress"])
    assert rc == 0
    return capsys.readouterr().out, json.loads(out.with_name(out.name + ".json").read_text())


@pytest.mark.shared_data
def test_a_bonnet_in_view_is_found_kept_out_and_reported(shared_data, tmp_path, capsys):
    """The real 06 clip at half size with a static bonnet pasted over its bottom (derived): from the
    MIN_MOVING-th moving pair on the run record counts the pairs whose road cue kept the body out, and the
    summary says so; the clean clip has none."""
    clean = shared_data / "kitti" / "06-clip"
    derived = write_kitti_variant(clean, tmp_path / "bonnet", 0.5, bonnet=BonnetOverlay())
    text, record = _run(derived, tmp_path / "b.txt", capsys)
    body = record["body_in_view"]
    assert body["first_pair"] == MIN_MOVING - 1 and body["pairs"] == 50 - (MIN_MOVING - 1)
    assert BonnetOverlay().height < body["height_share"] < BonnetOverlay().height + 0.1  # its middle, and the margin
    assert "the camera's own vehicle is in view" in text and f"over {body['pairs']} pair(s)" in text
    text, record = _run(clean, tmp_path / "c.txt", capsys)
    assert record["body_in_view"] == {"pairs": 0, "first_pair": None, "height_share": 0.0}
    assert "own vehicle" not in text
