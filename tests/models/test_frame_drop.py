"""Frames read as unreadable for training (pairvo.models.data.FrameDrop, mark_unreadable): the tables
they give are the feature stage's own for a frame it could not read."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest

from pairvo.features.pair_tables import open_table
from pairvo.features.preset import load_feature_preset
from pairvo.models.data import FrameDrop, SequenceKey, load_sequence, mark_unreadable
from pairvo.models.feature_spec import PAIR_FEATURES
from pairvo.pipelines.extraction.extract import extract_features
from pairvo.pipelines.extraction.sources import Source

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "features"))
from feature_fixtures import make_sequence  # noqa: E402

SCENE = {"scenario": "open_road", "split": "train", "sequence": 0, "seed": 1}


def _dataset(root: Path, broken: dict[int, bytes] | None) -> Path:
    make_sequence(root / "render" / "open_road" / "train" / "00", n=7, broken=broken, scene=SCENE)
    conf, chunk = load_feature_preset("sift")
    return extract_features(conf, [Source(f"synthetic:{root / 'render'}", "")], root / "ds", chunk, progress=False)


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_marked_pairs_are_what_the_feature_stage_writes_for_an_unreadable_frame(tmp_path):
    intact = _dataset(tmp_path / "intact", None)
    broken = _dataset(tmp_path / "broken", {3: b"\x89PNG\r\n\x1a\n truncated"})
    pairs = open_table(intact, "pairs").to_table().sort_by("pair")
    matches = open_table(intact, "matches").to_table()
    marked, marked_matches = mark_unreadable(pairs, matches, np.array([3]))
    want = open_table(broken, "pairs").to_table().sort_by("pair").to_pylist()
    got = marked.to_pylist()
    for p in (2, 3):  # frame 3 is in pairs 2 → 3 and 3 → 4
        assert want[p]["status"] == got[p]["status"] == "unreadable_frame"
        differ = [c for c in want[p] if not _same(want[p][c], got[p][c])]
        assert differ == [], f"pair {p}: {differ}"
    for p in (0, 1, 5):  # untouched (pair 4 follows the gap: its motion prior would start afresh)
        assert got[p] == pairs.to_pylist()[p]
    assert set(pc.unique(marked_matches["pair"]).to_pylist()) == {0, 1, 4, 5}
    kept = pc.invert(pc.is_in(matches["pair"], value_set=pa.array([2, 3], pa.int32())))
    assert marked_matches.num_rows == matches.filter(kept).num_rows < matches.num_rows


def test_frame_drop_draws_runs_by_name_and_seed():
    drop = FrameDrop(0.05, max_run=3, seed=0)
    a = drop.frames("night/train-00", 400)
    assert np.array_equal(a, drop.frames("night/train-00", 400))  # deterministic
    assert not np.array_equal(a, drop.frames("night/train-01", 400))
    assert not np.array_equal(a, FrameDrop(0.05, 3, seed=1).frames("night/train-00", 400))
    assert a.min() >= 1 and a.max() < 400 and np.all(np.diff(a) > 0)
    gaps = np.diff(a)
    assert np.all((gaps == 1) | (gaps >= 3))  # runs apart by two readable frames at least
    runs = np.split(a, np.nonzero(gaps > 1)[0] + 1)
    assert max(len(r) for r in runs) <= 3
    share = np.mean([len(drop.frames(f"s{k}", 400)) / 400 for k in range(40)])
    assert 0.035 < share < 0.065
    assert FrameDrop(0.0).frames("x", 400).size == 0


def test_dropped_frames_reach_the_tensors_as_flagged_pairs(tiny_features):
    key = SequenceKey("park", "train-00", "train")
    clean = load_sequence(tiny_features, key, 32)
    drop = FrameDrop(0.2, 2, seed=0)
    dropped = load_sequence(tiny_features, key, 32, drop=drop)
    frames = drop.frames("park/train-00", len(clean) + 1)
    assert frames.size
    flagged = np.isin(np.arange(len(clean)), frames) | np.isin(np.arange(len(clean)) + 1, frames)
    assert not dropped.mask[flagged].any() and clean.mask[flagged].any()
    assert np.array_equal(dropped.target, clean.target)  # the truth stays: what the network learns
    col = PAIR_FEATURES.index("status_unreadable_frame")
    assert np.array_equal(dropped.pairs[:, col] > 0.5, flagged)


@pytest.mark.parametrize("fraction, max_run", [(-0.1, 3), (0.6, 3), (0.05, 0)])
def test_frame_drop_refuses_a_share_or_run_out_of_range(fraction, max_run):
    with pytest.raises(ValueError, match="fraction|max_run"):
        FrameDrop(fraction, max_run)
