"""extract-features on odd input (issue 12): a frame of another size, a short ground truth, bad options."""

from __future__ import annotations

import logging

import cv2
from feature_fixtures import H, W, make_sequence

from pairvo.features.pair_tables import open_table
from pairvo.features.preset import load_feature_preset
from pairvo.pipelines.extract_features import cli
from pairvo.pipelines.extraction.extract import extract_features
from pairvo.pipelines.extraction.sources import Source


def test_a_frame_of_another_size_flags_its_pairs_and_is_named(tmp_path, tiny_preset, caplog):
    seq = make_sequence(tmp_path / "s", n=7)
    odd = seq / "image_0" / "000003.png"
    cv2.imwrite(str(odd), cv2.resize(cv2.imread(str(odd), cv2.IMREAD_GRAYSCALE), (2 * W, 2 * H)))
    conf, chunk = load_feature_preset(tiny_preset)
    caplog.set_level(logging.WARNING, logger="pairvo")
    out = extract_features(conf, [Source(f"kitti:{seq}", "k")], tmp_path / "ds", chunk, progress=False)
    pairs = open_table(out, "pairs").to_table().to_pandas().sort_values("pair")
    st = dict(zip(pairs.pair, pairs.status))
    assert st[2] == st[3] == "frame_size_mismatch"  # the two pairs frame 3 is in
    assert st[0] == st[1] == st[4] == st[5] == "ok"
    assert pairs.set_index("pair").loc[[2, 3], "n_matches"].eq(0).all()
    warned = [r.getMessage() for r in caplog.records if "000003.png" in r.getMessage()]
    assert len(warned) == 1 and f"{2 * W}x{2 * H}" in warned[0] and f"{W}x{H}" in warned[0]


def test_a_short_ground_truth_leaves_the_last_pairs_without_truth(tmp_path, tiny_preset, caplog):
    seq = make_sequence(tmp_path / "s", n=6)
    lines = (seq / "poses.txt").read_text().splitlines(keepends=True)
    (seq / "poses.txt").write_text("".join(lines[:4]))
    conf, chunk = load_feature_preset(tiny_preset)
    caplog.set_level(logging.WARNING, logger="pairvo")
    out = extract_features(conf, [Source(f"kitti:{seq}", "k")], tmp_path / "ds", chunk, progress=False)
    pairs = open_table(out, "pairs").to_table().to_pandas().sort_values("pair")
    assert len(pairs) == 5
    assert pairs.gt_tx.iloc[:3].notna().all() and pairs.gt_tx.iloc[3:].isna().all()
    assert any("4 poses for 6 images" in r.getMessage() for r in caplog.records)


def test_workers_must_be_positive(tmp_path, capsys):
    seq = make_sequence(tmp_path / "s", n=3)
    for bad in ("0", "-2"):
        assert (
            cli(["--source", f"kitti:{seq}", "--scenario", "k", "--out", str(tmp_path / "ds"), "--workers", bad]) == 2
        )
        assert "argument --workers: expected an integer >= 1" in capsys.readouterr().err
    assert not (tmp_path / "ds").exists()
