"""scenario_report's illumination sections: the per-set normalisation table, the comparison of
normalisation methods on real and derived sets, and the feature-stage timing it provides."""

import dataclasses

from pairvo.core.config import build
from pairvo.features.pair_tables import read_manifest
from pairvo.pipelines.report.config import RealConfig


def test_the_illumination_table(tiny_features):
    from types import SimpleNamespace

    from pairvo.pipelines.report.data import NA, illumination
    from pairvo.pipelines.report.markdown import render_markdown
    from pairvo.pipelines.report.results import ReportResults
    from pairvo.pipelines.report.tables import illumination_rows

    test = [e for e in read_manifest(tiny_features)["sequences"] if e["split"] == "test"]
    sets = {"park": [SimpleNamespace(tensors=SimpleNamespace(name=f"park/{e['sequence']}")) for e in test]}
    ill = illumination(tiny_features, sets, {"park": "synthetic"})
    park = ill["park"]
    assert park["data"] == "synthetic" and park["frames"] == park["pairs"] + 1 == 14
    assert abs(sum(park["normalisation"].values()) - 1.0) < 1e-9
    assert park["median_n_matches"] >= park["median_n_psc_inliers"] > 0
    # an old dataset without the normalisation columns, beside one with them
    ill["old"] = {
        "data": "real",
        "frames": 3,
        "pairs": 2,
        "normalisation": {NA: 1.0},
        "median_n_matches": 10.0,
        "median_n_psc_inliers": 4.0,
    }
    ill["new"] = {
        "data": "derived",
        "frames": 4,
        "pairs": 3,
        "normalisation": {"clahe": 0.25, "none": 0.75},
        "median_n_matches": 12.0,
        "median_n_psc_inliers": 5.5,
    }
    header, rows = illumination_rows(ill)
    assert header[2] == "norm none [%]" and header[-3] == f"norm {NA} [%]" and "norm clahe [%]" in header
    assert rows[1][0] == "old (real)" and rows[1][header.index(f"norm {NA} [%]")] == "100"
    assert rows[2][header.index("norm clahe [%]")] == "25" and rows[2][-1] == "5.5"
    results = {
        "generated": "now",
        "feature_preset": "sift",
        "wall_time_s": 1.0,
        "goals": [],
        "methods": {},
        "generalization_ate": {},
        "test_sets": {},
        "cells": [],
        "notes": [],
        "illumination": ill,
    }
    assert "## Illumination" in render_markdown(ReportResults.from_dict(results))


COMPARISON_KEYS = {
    "pairs",
    "median_n_matches",
    "median_n_ransac_inliers",
    "median_n_psc_inliers",
    "pairs_not_ok",
    "pairs_without_e",
    "median_rot_err_deg",
    "median_tdir_err_deg",
    "frames",
    "frames_by_normalisation",
    "share_frames_normalised",
    "drift_true_step_pct",
}


def _tiny_kitti(folder, gains=None):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent / "features"))
    from feature_fixtures import make_sequence

    from pairvo.pipelines.readers import open_sequence

    return open_sequence(f"kitti:{make_sequence(folder, n=5, gains=gains)}")


def test_compare_normalisations_on_a_tiny_sequence(tmp_path):
    import numpy as np

    from pairvo.features.preset import load_feature_preset
    from pairvo.pipelines.report.illumination import compare_normalisations

    conf, _ = load_feature_preset("sift")
    assert conf.detect.normalise.value == "auto"
    bright = _tiny_kitti(tmp_path / "bright")
    out = compare_normalisations(bright, conf, ["none", "auto", "none"])
    assert (out["frames"], out["pairs"], list(out["methods"])) == (5, 4, ["none", "auto"])
    assert abs(out["path_length_m"] - 0.4) < 1e-9
    for m in out["methods"].values():
        assert set(m) == COMPARISON_KEYS and m["pairs"] == 4 and m["frames"] == 5
        assert m["median_n_matches"] >= m["median_n_ransac_inliers"] > 0 and m["pairs_not_ok"] == 0
        assert 0 <= m["median_rot_err_deg"] < 180 and np.isfinite(m["drift_true_step_pct"])
    raw, auto = out["methods"]["none"], out["methods"]["auto"]
    # auto leaves bright frames alone: the very pairs of raw frames (shared, and so when streamed alone)
    assert raw["frames_by_normalisation"] == {"none": 5} and raw["share_frames_normalised"] == 0.0
    assert auto == raw and out["reused"] == {"auto": "none"}
    assert out["stream_seconds"]["auto"] == out["stream_seconds"]["none"] > 0  # one stream, timed once
    assert compare_normalisations(bright, conf, ["auto"])["methods"]["auto"] == raw
    # dark frames: auto normalises every one, raw none
    dark = compare_normalisations(_tiny_kitti(tmp_path / "dark", gains=[0.12] * 5), conf, ["none", "auto", "clahe"])
    assert dark["reused"] in ({}, {"clahe": "auto"})  # auto chose clahe on every frame: clahe shares its stream
    assert dark["methods"]["none"]["share_frames_normalised"] == 0.0
    assert dark["methods"]["auto"]["share_frames_normalised"] == 1.0
    assert set(dark["methods"]["auto"]["frames_by_normalisation"]) <= {"clahe", "blur_clahe"}
    assert dark["methods"]["clahe"]["frames_by_normalisation"] == {"clahe": 5}


def test_the_feature_stage_is_timed_from_the_comparison_when_it_streamed_the_real_clip(tmp_path):
    """The comparison has already streamed kitti_06 under the preset: the report takes that
    time instead of decoding and streaming the clip once more (here nothing is there to read)."""
    from pairvo.pipelines.report.data import feature_stage_timing

    comparison = {
        "preset": "auto",
        "feature_preset": "sift",
        "sets": {"kitti_06": {"frames": 51, "stream_seconds": {"none": 2.0, "auto": 2.55}}},
    }
    timing = feature_stage_timing({}, tmp_path / "features", tmp_path / "missing", ["kitti_06"], comparison)
    assert timing == {
        "set": "kitti_06",
        "frames": 51,
        "seconds": 2.55,
        "ms_per_frame": 50.0,
        "feature_preset": "sift",
    }


def test_the_normalisation_comparison_table(tmp_path):
    import pytest

    from pairvo.core.errors import ConfigError
    from pairvo.features.preset import load_feature_preset
    from pairvo.pipelines.report.config import COMPARE_NORMALISATIONS, normalisation_methods
    from pairvo.pipelines.report.html_page import render_html
    from pairvo.pipelines.report.illumination import compare_normalisations
    from pairvo.pipelines.report.markdown import render_markdown
    from pairvo.pipelines.report.results import ReportResults
    from pairvo.pipelines.report.tables import COMPARISON_TITLE, comparison_rows

    def real(**kw):
        return build(RealConfig, kw)

    assert normalisation_methods(real(), "auto") == list(COMPARE_NORMALISATIONS)
    assert normalisation_methods(real(compare_normalisations=False), "auto") == []
    assert normalisation_methods(real(compare_normalisations=[]), "auto") == []
    assert normalisation_methods(real(compare_normalisations=["none"]), "auto") == ["none", "auto"]
    assert normalisation_methods(real(compare_normalisations=["none", "auto"]), "clahe") == ["none", "auto", "clahe"]
    with pytest.raises(ConfigError, match="unknown method"):
        normalisation_methods(real(compare_normalisations=["sharpen"]), "auto")
    conf, _ = load_feature_preset("sift")
    cmp = compare_normalisations(_tiny_kitti(tmp_path / "seq"), conf, ["none", "auto"])
    comparison = {
        "methods": ["none", "auto"],
        "preset": "auto",
        "feature_preset": "sift",
        "seconds": 1.0,
        "sets": {"kitti_06": {"data": "real", **cmp}, "kitti_derived_night_dim": {"data": "derived", **cmp}},
    }
    header, rows = comparison_rows(comparison)
    assert len(rows) == 4 and len(header) == len(rows[0]) == 9
    assert rows[0][:2] == ["kitti_06 (real)", "none"] and rows[1][1] == "auto (preset)"
    assert rows[2][0] == "kitti_derived_night_dim (derived)"
    assert rows[0][2:] == rows[1][2:] and rows[0][4] == "0 / 4" and rows[0][7] == "0"
    results = {
        "generated": "now",
        "feature_preset": "sift",
        "wall_time_s": 1.0,
        "goals": [],
        "methods": {},
        "generalization_ate": {},
        "test_sets": {},
        "cells": [],
        "notes": [],
        "illumination_comparison": comparison,
    }
    results = ReportResults.from_dict(results)
    md = render_markdown(results)
    assert f"## {COMPARISON_TITLE}" in md and "| kitti_06 (real) | auto (preset) |" in md
    assert "zero rotation and straight ahead" in md
    page = render_html(results)
    assert COMPARISON_TITLE in page and "<td>auto (preset)</td>" in page
    assert "## Illumination normalisation" not in render_markdown(
        dataclasses.replace(results, illumination_comparison=None)
    )


def test_the_comparison_runs_on_the_real_clip(tiny_features, shared_data, tmp_path):
    from pairvo.pipelines.report.data import illumination_comparison
    from pairvo.pipelines.report.derived import write_kitti_variant

    write_kitti_variant(shared_data / "kitti" / "06-clip", tmp_path / "data" / "kitti_06", 0.5)
    conf = build(RealConfig, {"compare_normalisations": ["none"]})
    comp = illumination_comparison(
        conf, read_manifest(tiny_features), tiny_features, tmp_path / "data", ["kitti_06"], {"kitti_06": "real"}
    )
    assert comp["methods"] == ["none", "auto"] and comp["preset"] == "auto" and comp["feature_preset"] == "sift"
    real = comp["sets"]["kitti_06"]
    assert real["data"] == "real" and real["pairs"] == 50 and real["reused"] == {"auto": "none"}
    raw = real["methods"]["none"]
    assert raw["pairs_not_ok"] == 0 and raw["median_n_ransac_inliers"] > 100
    assert raw["median_rot_err_deg"] < 0.2 and raw["median_tdir_err_deg"] < 2 and raw["drift_true_step_pct"] < 5
    assert (
        illumination_comparison(
            build(RealConfig, {"compare_normalisations": False}),
            read_manifest(tiny_features),
            tiny_features,
            tmp_path / "data",
            ["kitti_06"],
            {},
        )
        is None
    )
