"""The paired night (paper 001's night on a day route): a day sequence's route, timing, mount, layout and
traffic rendered under the night preset's lighting, as its own scenario ``<day>_night``."""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest

from pairvo.core.errors import ConfigError
from pairvo.pipelines.synth import load_synth_preset, paired_night_config
from pairvo.pipelines.synth.writer import SequenceTask, Split, existing_state
from pairvo.pipelines.synthesize import cli, synthesize, synthesize_paired_night

FRAMES = 3


def day_conf():
    # dense traffic so that a few frames surely show moving objects (as conftest's day sequence)
    return load_synth_preset(
        "open_road",
        overrides={
            "trajectory": {"source": "procedural"},
            "scene": {"cars_oncoming_per_km": 60.0, "cars_same_per_km": 40.0},
        },
    )


def _poses(seq):
    return np.loadtxt(seq / "poses.txt").reshape(-1, 3, 4)


def _meta(seq):
    return json.loads((seq / "scene.json").read_text())


def _pngs(seq, sub):
    return [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted((seq / sub).glob("*.png"))]


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """One day test sequence, its paired night (street lamps) and its paired night without lamps."""
    root = tmp_path_factory.mktemp("paired")
    day = day_conf()
    d = synthesize(day, root, "test", 1, FRAMES, seed=4, progress=False) / "00"
    n = synthesize_paired_night(day, root, "test", 1, FRAMES, seed=4, progress=False) / "00"
    bare = synthesize_paired_night(day, root / "nolamps", "test", 1, FRAMES, seed=4, lamps=False, progress=False) / "00"
    return day, d, n, bare


def test_paired_night_drives_the_day_route(pair):
    day, d, n, _ = pair
    assert n == d.parents[2] / "open_road_night" / "test" / "00"
    assert np.abs(_poses(n) - _poses(d)).max() <= 1e-9
    assert (n / "times.txt").read_text() == (d / "times.txt").read_text()
    assert (n / "calib.txt").read_text() == (d / "calib.txt").read_text()
    md, mn = _meta(d), _meta(n)
    assert mn["scene_seed"] == md["scene_seed"] and mn["camera_mount"] == md["camera_mount"]
    assert mn["camera"] == md["camera"] and mn["trajectory"] == md["trajectory"]
    assert mn["moving_objects"] == md["moving_objects"] and len(md["moving_objects"]) > 0
    for part in ("camera", "trajectory", "scene"):
        assert mn["config"][part] == md["config"][part]
    assert mn["scenario"] == "open_road_night" and mn["config"]["photometry"]["lighting"] == "night"
    assert mn["config"]["photometry"] == load_synth_preset("night").to_dict()["photometry"]
    pw = mn["paired_with"]
    assert pw["scenario"] == "open_road" and pw["split"] == "test" and pw["sequence"] == "00"
    assert pw["scene_seed"] == md["scene_seed"] and pw["fingerprint"] == md["fingerprint"]
    assert (n / pw["folder"]).resolve() == d.resolve()
    assert "paired_with" not in md


def test_paired_night_is_darker_and_only_the_lighting_differs(pair):
    _, d, n, bare = pair
    day_img, night_img = _pngs(d, "image_0"), _pngs(n, "image_0")
    for a, b in zip(day_img, night_img):
        assert b.mean() < 0.5 * a.mean()
    # without street lamps the geometry is the day's to the byte: depth and object ids alike
    for sub in ("depth", "object_id"):
        for a, b in zip(_pngs(d, sub), _pngs(bare, sub)):
            assert np.array_equal(a, b), sub
    # the lamps add their poles and nothing else: nearly every pixel sees the day's surface
    for a, b in zip(_pngs(d, "depth"), _pngs(n, "depth")):
        assert np.mean(a == b) > 0.95
    assert _meta(bare)["config"]["photometry"]["lamp_spacing"] == 0.0


def test_paired_night_resume_and_fingerprint(pair, tmp_path):
    day, d, n, _ = pair
    root = d.parents[2]
    stamp = (n / "scene.json").stat().st_mtime_ns
    synthesize_paired_night(day, root, "test", 1, FRAMES, seed=4, progress=False)  # complete: skipped
    assert (n / "scene.json").stat().st_mtime_ns == stamp
    conf = paired_night_config(day)
    task = SequenceTask(conf, Split.TEST, 0, 4, FRAMES, str(n.parent), paired_day=day)
    assert existing_state(task) == "same"
    # a change of the day's (unused) photometry re-keys the pair: the record of the day fingerprint stays true
    other_day = dataclasses.replace(day, photometry=dataclasses.replace(day.photometry, exposure=1.2))
    assert existing_state(dataclasses.replace(task, paired_day=other_day)) == "different"
    # unpaired, the same night config is another sequence (its own scene seed)
    assert existing_state(dataclasses.replace(task, paired_day=None)) == "different"
    with pytest.raises(ConfigError, match="different configuration"):
        synthesize_paired_night(other_day, root, "test", 1, FRAMES, seed=4, progress=False)


def test_paired_night_refuses_mismatched_configs(tmp_path):
    day = day_conf()
    conf = paired_night_config(day)
    with pytest.raises(ConfigError, match="scene"):
        synthesize(
            dataclasses.replace(conf, scene=load_synth_preset("night").scene),
            tmp_path,
            "test",
            1,
            2,
            progress=False,
            paired_day=day,
        )
    with pytest.raises(ConfigError, match="own scenario name"):
        synthesize(
            dataclasses.replace(conf, scenario="open_road"), tmp_path, "test", 1, 2, progress=False, paired_day=day
        )
    with pytest.raises(ConfigError, match="already a night"):
        paired_night_config("night")
    with pytest.raises(ConfigError, match="not night lighting"):
        paired_night_config(day, night="park")
    assert not any(tmp_path.iterdir())


def test_cli_night_route(tmp_path, capsys):
    assert cli(["--scenario", "open_road", "--split", "test", "--out", str(tmp_path), "--no-lamps"]) != 0
    assert "--night-route" in capsys.readouterr().err
    rc = cli(
        [
            "--scenario",
            "open_road",
            "--night-route",
            "--trajectory",
            "procedural",
            "--split",
            "val",
            "--frames",
            "2",
            "--out",
            str(tmp_path),
            "--workers",
            "1",
            "--no-progress",
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out.strip()
    assert out.endswith("open_road_night/val")
    meta = _meta(tmp_path / "open_road_night" / "val" / "00")
    assert meta["paired_with"]["scenario"] == "open_road" and meta["config"]["photometry"]["lighting"] == "night"


def test_demo_renders_extracts_and_pairs_the_night_route(tmp_path, monkeypatch):
    """configs/demo.yaml's night_route entry: rendered as its own test scenario, extracted under that name,
    and the pairing handed to the report's config (the report itself is stubbed out here)."""
    import dataclasses

    import yaml

    import pairvo.pipelines.report.build as sr
    from pairvo import configs
    from pairvo.features.pair_tables import read_manifest
    from pairvo.pipelines.corpus.chain import load_chain_config, run_chain
    from pairvo.pipelines.demo import DEFAULT_CONFIG

    entries = [
        r
        for r in yaml.safe_load(configs.config_path(None, DEFAULT_CONFIG).read_text())["synth"]
        if r.get("night_route")
    ]
    assert entries == [{"scenario": "open_road", "split": "test", "sequences": 1, "frames": 120, "night_route": True}]
    seen = {}
    monkeypatch.setattr(sr, "scenario_report", lambda conf, out: seen.update(vars(conf)) or tmp_path / "report.html")
    conf = load_chain_config(DEFAULT_CONFIG)
    conf = dataclasses.replace(
        conf,
        out=tmp_path,
        workers=1,
        synth=[dataclasses.replace(r, frames=2) for r in conf.synth if r.scenario == "open_road" and r.split == "test"],
    )
    run_chain(conf, progress=False)
    assert seen["paired_routes"] == {"open_road_night": "open_road"}
    seqs = read_manifest(tmp_path / "features")["sequences"]
    keys = {(s["scenario"], s["split"]) for s in (seqs if isinstance(seqs, list) else seqs.values())}
    assert keys == {("open_road", "test"), ("open_road_night", "test")}
    night = tmp_path / "synth" / "open_road_night" / "test" / "00"
    assert _meta(night)["paired_with"]["folder"] == "../../../open_road/test/00"
    assert np.abs(_poses(night) - _poses(tmp_path / "synth" / "open_road" / "test" / "00")).max() <= 1e-9
