"""benchmarks/bench_seed_spread.py's one-stage draws: each shifts its own stage's seed, only while open."""

from __future__ import annotations

import contextlib
import importlib
from unittest import mock

import cv2
import numpy as np
import pytest

from benchmarks.bench_seed_spread import _SEEDED, Draw, _one_draw, _shifted


@pytest.mark.parametrize("draw", list(_SEEDED))
def test_a_stage_draw_shifts_that_stages_seed_while_open(draw):
    module, name, arg = _SEEDED[draw]
    places = [importlib.import_module(module)]
    if draw is Draw.ESSENTIAL:  # fit_essential refits through two_view's own name
        places.append(importlib.import_module("pairvo.features.two_view"))
    seen: list[int] = []
    args = [None] * arg + [5]

    def call_all() -> None:
        for m in places:
            getattr(m, name)(*args)

    with contextlib.ExitStack() as stubs:
        for m in places:  # a stand-in stage that records the seed it is given
            stubs.enter_context(mock.patch.object(m, name, lambda *a, **k: seen.append(a[arg])))
        with _one_draw(draw, 2):
            call_all()
        call_all()  # closed: the stage's own seed again
        with _one_draw(draw, 0), _one_draw(Draw.ALL, 3):  # no shift, or the preset's seed: untouched
            call_all()
    n = len(places)
    assert seen == [_shifted(5, 2)] * n + [5] * n + [5] * n
    assert _shifted(5, 2) != 5


def test_the_matches_draw_shifts_opencvs_seed_where_match_pair_sets_it():
    pair = importlib.import_module("pairvo.features.pair")

    def draws(seed_with) -> np.ndarray:
        seed_with(5)
        return cv2.randu(np.zeros(8, np.float32), 0.0, 1.0).copy()

    with _one_draw(Draw.MATCHES, 3):
        inside = draws(pair.cv2.setRNGSeed)
        assert pair.cv2.imdecode is cv2.imdecode  # everything else is OpenCV's own
    assert pair.cv2 is cv2
    assert np.array_equal(inside, draws(lambda s: cv2.setRNGSeed(_shifted(s, 3))))
    assert not np.array_equal(inside, draws(cv2.setRNGSeed))


def test_the_rules_read_the_recorded_size_only_when_asked(shared_data):
    """``--recorded`` streams the rules' frames as recorded; by default they are halved as vo-infer
    halves them for the shipped SIFT models."""
    from benchmarks.bench_seed_spread import _reader

    clip = shared_data / "kitti" / "06-clip"
    recorded, half = _reader(clip, 1.0), _reader(clip)
    h, w = recorded.read_image(0).shape[:2]
    assert half.read_image(0).shape[:2] == (round(h / 2), round(w / 2))
    assert np.allclose(half.intrinsics.K[:2], recorded.intrinsics.K[:2] / 2, rtol=0.01)


def test_recorded_runs_write_their_own_results_file(monkeypatch):
    """A run with ``--recorded`` names its results ``…_recorded`` and passes scale 1 to every seed."""
    import benchmarks.bench_seed_spread as bench

    seen, written = [], []
    monkeypatch.setattr(bench, "spread", lambda seeds, draw, scale: seen.append(scale) or {"summary": {}})
    monkeypatch.setattr(bench, "write_results", lambda name, res: written.append((name, res["resolution"])))
    monkeypatch.setattr(bench, "CLIPS", {})
    bench.main(["--seeds", "1", "--recorded", "--draw", "all", "matches"])
    bench.main(["--seeds", "1"])
    assert seen == [1.0, 1.0, 0.5]
    assert [n for n, _ in written] == ["seed_spread_recorded", "seed_spread_matches_recorded", "seed_spread"]
    assert written[0][1].startswith("recorded") and written[2][1].startswith("half")
