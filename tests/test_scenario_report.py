"""scenario_report's data preparation: the real sets follow the feature dataset's config."""
import dataclasses
import shutil

from features.dataset import read_manifest
from pipelines.extract_features import Source, extract_features, load_preset
from pipelines.scenario_report import prepare_real_sets


def test_real_sets_are_redone_after_a_preset_upgrade(tiny_features, shared_data, tmp_path):
    features = tmp_path / "features"
    shutil.copytree(tiny_features, features)
    conf = {"_dir": str(tmp_path), "real": {"clip": str(shared_data / "kitti" / "06-clip"), "scale": 0.5,
                                            "derived_night": False}}
    assert prepare_real_sets(conf, features, tmp_path / "data") == ["kitti_real"]
    first = read_manifest(features)
    # a preset upgrade: the synthetic sequences are re-extracted under another config
    old, chunk = load_preset("sift")
    new = dataclasses.replace(old, match=dataclasses.replace(old.match, ratio=0.75))
    synthetic = [Source(e["source"], e["scenario"], e["split"]) for e in first["sequences"]
                 if e["scenario"] == "park"]
    extract_features(new, synthetic, features, chunk_frames=chunk, overwrite=True, progress=False)
    upgraded = read_manifest(features)
    assert upgraded["fingerprint"] != first["fingerprint"]
    # the report's own real set, written under the old config, is redone rather than refused
    prepare_real_sets(conf, features, tmp_path / "data")
    final = read_manifest(features)
    assert {e["fingerprint"] for e in final["sequences"]} == {upgraded["fingerprint"]}
    # and reused, not redone, when nothing changed
    parts = sorted((features / "pairs").rglob("scenario=kitti_real/**/*.parquet"))
    mtimes = [p.stat().st_mtime_ns for p in parts]
    prepare_real_sets(conf, features, tmp_path / "data")
    assert [p.stat().st_mtime_ns for p in parts] == mtimes
