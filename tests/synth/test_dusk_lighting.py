"""The per-sequence lighting "from dusk to deep night": a dusk level drawn from the sequence's seed, the
photometry it gives applied to that sequence's frames and recorded in scene.json; off, nothing changes."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import cv2
import numpy as np
import pytest

from pairvo.core.errors import ConfigError
from pairvo.pipelines.synth import LightingLevel, PhotometryConfig, load_synth_preset
from pairvo.pipelines.synth.config import DUSK_KEYS
from pairvo.pipelines.synthesize import synthesize, synthesize_paired_night

FRAMES = 2
#: a small, fast night: a procedural path at a quarter of KITTI's resolution
SMALL: dict[str, dict[str, Any]] = {"trajectory": {"source": "procedural"}, "camera": {"downscale": 4.0}}


def night(dusk_range=None, **photometry):
    ph = {**photometry, **({"dusk_range": list(dusk_range)} if dusk_range is not None else {})}
    return load_synth_preset("night", overrides={**SMALL, "photometry": ph})


def _meta(seq):
    return json.loads((seq / "scene.json").read_text())


def _pngs(seq, sub):
    return [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted((seq / sub).glob("*.png"))]


def test_the_draw_is_deterministic_in_range_and_differs_between_sequences():
    ph = night((0.2, 0.9)).photometry
    levels = [ph.draw_lighting(s) for s in range(300)]
    u = np.array([lv.dusk_level for lv in levels])
    assert 0.2 <= u.min() and u.max() <= 0.9 and u.max() - u.min() > 0.6
    assert len(set(u.tolist())) == 300  # every sequence its own level
    assert [ph.draw_lighting(s) for s in range(300)] == levels  # same seed, same level
    assert night((0.2, 0.9)).photometry.draw_lighting(7) == levels[7]
    # ambient and sky rise, gain falls, monotonically in u
    order = np.argsort(u)
    for key, sign in (("ambient", 1), ("sky", 1), ("gain", -1)):
        v = np.array([getattr(levels[i], key) for i in order])
        assert (sign * np.diff(v) > 0).all(), key


def test_the_ends_and_the_log_linear_middle():
    ph = night((0.0, 0.0)).photometry
    assert ph.draw_lighting(5) == LightingLevel(0.0, ph.ambient, ph.sky, ph.gain)  # deep night: the preset
    dusk = night((1.0, 1.0)).photometry.draw_lighting(5)
    assert dusk == LightingLevel(1.0, ph.dusk_ambient, ph.dusk_sky, ph.dusk_gain)
    mid = night((0.5, 0.5)).photometry.draw_lighting(5)
    assert mid.ambient == pytest.approx(np.sqrt(ph.ambient * ph.dusk_ambient))
    assert mid.sky == pytest.approx(np.sqrt(ph.sky * ph.dusk_sky))
    assert mid.gain == pytest.approx(np.sqrt(ph.gain * ph.dusk_gain))
    lit = ph.lit(mid)
    assert (lit.ambient, lit.sky, lit.gain) == (mid.ambient, mid.sky, mid.gain)
    assert dataclasses.replace(lit, ambient=ph.ambient, sky=ph.sky, gain=ph.gain) == ph  # nothing else changed
    assert ph.lit(None) is ph and night().photometry.draw_lighting(5) is None


@pytest.mark.parametrize("scenario", ["open_road", "park", "night"])
def test_the_draw_off_keeps_the_config_dict_and_fingerprint(scenario):
    conf = load_synth_preset(scenario)
    assert conf.photometry.dusk_range == ()
    fields = {f.name for f in dataclasses.fields(PhotometryConfig)}
    assert set(conf.to_dict()["photometry"]) == fields - set(DUSK_KEYS)  # the keys there were before the draw
    # unused dusk ends change nothing rendered, so neither the dict nor the fingerprint
    idle = dataclasses.replace(conf, photometry=dataclasses.replace(conf.photometry, dusk_ambient=0.3, dusk_gain=1.1))
    assert idle.to_dict() == conf.to_dict() and idle.fingerprint() == conf.fingerprint()


def test_the_draw_on_keys_the_config():
    off, on = night(), night((0.0, 1.0))
    assert set(DUSK_KEYS) <= set(on.to_dict()["photometry"])
    assert on.to_dict()["photometry"]["dusk_range"] == [0.0, 1.0]
    fps = {
        off.fingerprint(),
        on.fingerprint(),
        night((0.0, 0.5)).fingerprint(),
        night((0, 1), dusk_sky=0.4).fingerprint(),
    }
    assert len(fps) == 4


@pytest.fixture(scope="module")
def lit_sequences(tmp_path_factory):
    """The same small night sequence with the draw off, at deep night (u = 0) and at dusk (u = 1), and two
    sequences drawing their levels from the whole range."""
    root = tmp_path_factory.mktemp("dusk")
    out = {
        name: synthesize(night(r), root / name, "val", 1, FRAMES, seed=2, progress=False) / "00"
        for name, r in (("off", None), ("night", (0.0, 0.0)), ("dusk", (1.0, 1.0)))
    }
    drawn = synthesize(night((0.0, 1.0)), root / "drawn", "val", 2, FRAMES, seed=2, progress=False)
    return out, [drawn / "00", drawn / "01"]


def test_dusk_renders_brighter_than_deep_night_and_nothing_else_changes(lit_sequences):
    seqs, _ = lit_sequences
    off, deep, dusk = (_pngs(seqs[k], "image_0") for k in ("off", "night", "dusk"))
    assert all(np.array_equal(a, b) for a, b in zip(off, deep))  # u = 0 is the preset's lighting, byte for byte
    for a, b in zip(deep, dusk):
        assert b.mean() > a.mean() + 10, (a.mean(), b.mean())
    for sub in ("depth", "object_id"):  # the lighting's own random stream: geometry and traffic stay
        assert all(np.array_equal(a, b) for a, b in zip(_pngs(seqs["off"], sub), _pngs(seqs["dusk"], sub)))
    assert (seqs["off"] / "poses.txt").read_text() == (seqs["dusk"] / "poses.txt").read_text()


def test_scene_json_records_the_drawn_level(lit_sequences):
    seqs, drawn = lit_sequences
    assert "lighting" not in _meta(seqs["off"])  # a fixed lighting's scene.json stays as it was
    conf = night((0.0, 1.0))
    metas = [_meta(s) for s in drawn]
    for m in metas:
        assert m["lighting"] == conf.photometry.draw_lighting(m["scene_seed"]).to_dict()
        assert m["config"]["photometry"]["dusk_range"] == [0.0, 1.0]
    assert metas[0]["lighting"]["dusk_level"] != metas[1]["lighting"]["dusk_level"]
    assert _meta(seqs["dusk"])["lighting"] == {"dusk_level": 1.0, "ambient": 0.15, "sky": 0.3, "gain": 1.5}


def test_a_paired_night_draws_its_level_from_the_day_sequences_seed(tmp_path):
    day = load_synth_preset("open_road", overrides=SMALL)
    lit = night((0.0, 1.0))
    d = synthesize(day, tmp_path, "test", 1, FRAMES, seed=4, progress=False) / "00"
    n = synthesize_paired_night(day, tmp_path, "test", 1, FRAMES, seed=4, night=lit, progress=False) / "00"
    md, mn = _meta(d), _meta(n)
    assert mn["scene_seed"] == md["scene_seed"] and "lighting" not in md
    assert mn["lighting"] == lit.photometry.draw_lighting(md["scene_seed"]).to_dict()
    assert (n / "poses.txt").read_text() == (d / "poses.txt").read_text()


@pytest.mark.parametrize(
    "photometry,match",
    [
        ({"dusk_range": [0.8, 0.2]}, "dusk_range"),
        ({"dusk_range": [-0.1, 0.5]}, "dusk_range"),
        ({"dusk_range": [0.5, 1.5]}, "dusk_range"),
        ({"dusk_range": [0.5]}, "dusk_range"),
        ({"dusk_range": [0.1, 0.2, 0.3]}, "dusk_range"),
        ({"dusk_range": 0.5}, "dusk_range"),
        ({"dusk_range": [0.0, 1.0], "dusk_ambient": 0.0}, "dusk_ambient"),
        ({"dusk_range": [0.0, 1.0], "gain": -1.0}, "gain"),
    ],
)
def test_bad_dusk_settings_are_refused(photometry: dict[str, Any], match: str):
    with pytest.raises(ConfigError, match=match):
        load_synth_preset("night", overrides={"photometry": photometry})


def test_the_draw_needs_night_lighting():
    with pytest.raises(ConfigError, match="dusk_range"):
        load_synth_preset("open_road", overrides={"photometry": {"dusk_range": [0.0, 1.0]}})
