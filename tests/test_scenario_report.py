"""scenario_report's data preparation: the real sets follow the feature dataset's config."""

import dataclasses
import shutil

from pairvo.core.config import build
from pairvo.features.pair_tables import read_manifest
from pairvo.features.preset import load_feature_preset
from pairvo.pipelines.extraction.extract import extract_features
from pairvo.pipelines.extraction.sources import Source
from pairvo.pipelines.report.config import RealConfig
from pairvo.pipelines.report.data import prepare_real_sets


def test_real_sets_are_redone_after_a_preset_upgrade(tiny_features, shared_data, tmp_path):
    features = tmp_path / "features"
    shutil.copytree(tiny_features, features)
    clips = {"kitti_06": str(shared_data / "kitti" / "06-clip")}
    conf = build(RealConfig, {"clips": clips, "scale": 0.5, "derived_night": False})
    assert prepare_real_sets(conf, features, tmp_path / "data") == ["kitti_06"]
    first = read_manifest(features)
    # a preset upgrade: the synthetic sequences are re-extracted under another config
    old, chunk = load_feature_preset("sift")
    new = dataclasses.replace(old, match=dataclasses.replace(old.match, ratio=0.75))
    synthetic = [Source(e["source"], e["scenario"], e["split"]) for e in first["sequences"] if e["scenario"] == "park"]
    extract_features(new, synthetic, features, chunk_frames=chunk, overwrite=True, progress=False)
    upgraded = read_manifest(features)
    assert upgraded["fingerprint"] != first["fingerprint"]
    # the report's own real set, written under the old config, is redone rather than refused
    prepare_real_sets(conf, features, tmp_path / "data")
    final = read_manifest(features)
    assert {e["fingerprint"] for e in final["sequences"]} == {upgraded["fingerprint"]}
    # and reused, not redone, when nothing changed
    parts = sorted((features / "pairs").rglob("scenario=kitti_06/**/*.parquet"))
    mtimes = [p.stat().st_mtime_ns for p in parts]
    prepare_real_sets(conf, features, tmp_path / "data")
    assert [p.stat().st_mtime_ns for p in parts] == mtimes


def test_both_derived_nights_are_real_sets_labelled_derived(tiny_features, shared_data, tmp_path, monkeypatch):
    import json

    import pytest

    import pairvo.pipelines.extraction.extract as ef
    from pairvo.core.errors import ConfigError
    from pairvo.pipelines.report.config import DERIVED_SETS, night_variants
    from pairvo.pipelines.report.derived import NIGHT_VARIANTS

    def real(**kw):
        return build(RealConfig, kw)

    assert DERIVED_SETS == {"kitti_derived_night_dim": "derived", "kitti_derived_night_lit": "derived"}
    assert night_variants(real()) == night_variants(real(derived_night=True)) == list(NIGHT_VARIANTS)
    assert night_variants(real(derived_night=False)) == []
    assert night_variants(real(derived_night=["derived_night_lit"])) == ["derived_night_lit"]
    with pytest.raises(ConfigError, match="unknown variant"):
        night_variants(real(derived_night=["derived_night_foggy"]))
    calls = []
    monkeypatch.setattr(ef, "extract_features", lambda conf, sources, *a, **k: calls.append(sources))
    kitti = shared_data / "kitti"
    conf = real(clips={"kitti_06": str(kitti / "06-clip"), "kitti_01": str(kitti / "01-clip")}, scale=0.5)
    names = prepare_real_sets(conf, tiny_features, tmp_path / "data")
    assert names == ["kitti_06", "kitti_01", "kitti_derived_night_dim", "kitti_derived_night_lit"]
    assert conf.set_kinds() == {"kitti_06": "real", "kitti_01": "real", **DERIVED_SETS}
    assert [s.scenario for s in calls[0]] == names and {s.split for s in calls[0]} == {"test"}
    for name in names:
        meta = json.loads((tmp_path / "data" / name / "variant.json").read_text())
        assert meta["data"] == conf.set_kinds()[name]
        assert len(list((tmp_path / "data" / name / "image_0").glob("*.png"))) == 51
    # the derived nights are the first clip's (06: 1226x370 halved), not the 01 clip's (1241x376)
    for name in DERIVED_SETS:
        assert meta_size(tmp_path / "data" / name) == meta_size(tmp_path / "data" / "kitti_06") == (613, 185)
    assert meta_size(tmp_path / "data" / "kitti_01") == (620, 188)


def meta_size(folder):
    """A KITTI-layout folder's frame size (width, height)."""
    import cv2

    image = cv2.imread(str(folder / "image_0" / "000000.png"), cv2.IMREAD_UNCHANGED)
    return image.shape[1], image.shape[0]
