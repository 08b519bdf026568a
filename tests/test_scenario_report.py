"""scenario_report's data preparation: the real sets follow the feature dataset's config."""

import dataclasses
import html
import json
import shutil

from core.config import build
from features.dataset import read_manifest
from features.preset import load_preset
from pipelines.dataset.extract import extract_features
from pipelines.dataset.sources import Source
from pipelines.report.config import RealConfig
from pipelines.report.data import prepare_real_sets


def test_real_sets_are_redone_after_a_preset_upgrade(tiny_features, shared_data, tmp_path):
    features = tmp_path / "features"
    shutil.copytree(tiny_features, features)
    conf = build(RealConfig, {"clip": str(shared_data / "kitti" / "06-clip"), "scale": 0.5, "derived_night": False})
    assert prepare_real_sets(conf, features, tmp_path / "data") == ["kitti_real"]
    first = read_manifest(features)
    # a preset upgrade: the synthetic sequences are re-extracted under another config
    old, chunk = load_preset("sift")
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
    parts = sorted((features / "pairs").rglob("scenario=kitti_real/**/*.parquet"))
    mtimes = [p.stat().st_mtime_ns for p in parts]
    prepare_real_sets(conf, features, tmp_path / "data")
    assert [p.stat().st_mtime_ns for p in parts] == mtimes


def test_both_derived_nights_are_real_sets_labelled_derived(tiny_features, shared_data, tmp_path, monkeypatch):
    import json

    import pytest

    import pipelines.dataset.extract as ef
    from core.errors import ConfigError
    from pipelines.report.config import REAL_SETS, night_variants
    from pipelines.report.derived import NIGHT_VARIANTS

    def real(**kw):
        return build(RealConfig, kw)

    assert REAL_SETS == {
        "kitti_real": "real",
        "kitti_derived_night_dim": "derived",
        "kitti_derived_night_lit": "derived",
    }
    assert night_variants(real()) == night_variants(real(derived_night=True)) == list(NIGHT_VARIANTS)
    assert night_variants(real(derived_night=False)) == []
    assert night_variants(real(derived_night=["derived_night_lit"])) == ["derived_night_lit"]
    with pytest.raises(ConfigError, match="unknown variant"):
        night_variants(real(derived_night=["derived_night_foggy"]))
    calls = []
    monkeypatch.setattr(ef, "extract_features", lambda conf, sources, *a, **k: calls.append(sources))
    conf = real(clip=str(shared_data / "kitti" / "06-clip"), scale=0.5)
    names = prepare_real_sets(conf, tiny_features, tmp_path / "data")
    assert names == ["kitti_real", "kitti_derived_night_dim", "kitti_derived_night_lit"]
    assert [s.scenario for s in calls[0]] == names and {s.split for s in calls[0]} == {"test"}
    for name in names:
        meta = json.loads((tmp_path / "data" / name / "variant.json").read_text())
        assert meta["data"] == REAL_SETS[name]
        assert len(list((tmp_path / "data" / name / "image_0").glob("*.png"))) == 51


def test_the_illumination_table(tiny_features):
    from types import SimpleNamespace

    from pipelines.report.data import NA, illumination
    from pipelines.report.markdown import render_markdown
    from pipelines.report.results import ReportResults
    from pipelines.report.tables import illumination_rows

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

    from pipelines.readers import open_sequence

    return open_sequence(f"kitti:{make_sequence(folder, n=5, gains=gains)}")


def test_compare_normalisations_on_a_tiny_sequence(tmp_path):
    import numpy as np

    from features.preset import load_preset
    from pipelines.report.illumination import compare_normalisations

    conf, _ = load_preset("sift")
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
    """The comparison has already streamed kitti_real under the preset: the report takes that
    time instead of decoding and streaming the clip once more (here nothing is there to read)."""
    from pipelines.report.data import feature_stage_timing

    comparison = {
        "preset": "auto",
        "feature_preset": "sift",
        "sets": {"kitti_real": {"frames": 51, "stream_seconds": {"none": 2.0, "auto": 2.55}}},
    }
    timing = feature_stage_timing({}, tmp_path / "features", tmp_path / "missing", ["kitti_real"], comparison)
    assert timing == {
        "set": "kitti_real",
        "frames": 51,
        "seconds": 2.55,
        "ms_per_frame": 50.0,
        "feature_preset": "sift",
    }


def test_the_normalisation_comparison_table(tmp_path):
    import pytest

    from core.errors import ConfigError
    from features.preset import load_preset
    from pipelines.report.config import COMPARE_NORMALISATIONS, normalisation_methods
    from pipelines.report.html_page import render_html
    from pipelines.report.illumination import compare_normalisations
    from pipelines.report.markdown import render_markdown
    from pipelines.report.results import ReportResults
    from pipelines.report.tables import COMPARISON_TITLE, comparison_rows

    def real(**kw):
        return build(RealConfig, kw)

    assert normalisation_methods(real(), "auto") == list(COMPARE_NORMALISATIONS)
    assert normalisation_methods(real(compare_normalisations=False), "auto") == []
    assert normalisation_methods(real(compare_normalisations=[]), "auto") == []
    assert normalisation_methods(real(compare_normalisations=["none"]), "auto") == ["none", "auto"]
    assert normalisation_methods(real(compare_normalisations=["none", "auto"]), "clahe") == ["none", "auto", "clahe"]
    with pytest.raises(ConfigError, match="unknown method"):
        normalisation_methods(real(compare_normalisations=["sharpen"]), "auto")
    conf, _ = load_preset("sift")
    cmp = compare_normalisations(_tiny_kitti(tmp_path / "seq"), conf, ["none", "auto"])
    comparison = {
        "methods": ["none", "auto"],
        "preset": "auto",
        "feature_preset": "sift",
        "seconds": 1.0,
        "sets": {"kitti_real": {"data": "real", **cmp}, "kitti_derived_night_dim": {"data": "derived", **cmp}},
    }
    header, rows = comparison_rows(comparison)
    assert len(rows) == 4 and len(header) == len(rows[0]) == 9
    assert rows[0][:2] == ["kitti_real (real)", "none"] and rows[1][1] == "auto (preset)"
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
    assert f"## {COMPARISON_TITLE}" in md and "| kitti_real (real) | auto (preset) |" in md
    assert "zero rotation and straight ahead" in md
    page = render_html(results)
    assert COMPARISON_TITLE in page and "<td>auto (preset)</td>" in page
    assert "## Illumination normalisation" not in render_markdown(
        dataclasses.replace(results, illumination_comparison=None)
    )


def test_the_comparison_runs_on_the_real_clip(tiny_features, shared_data, tmp_path):
    from pipelines.report.data import illumination_comparison
    from pipelines.report.derived import write_kitti_variant

    write_kitti_variant(shared_data / "kitti" / "06-clip", tmp_path / "data" / "kitti_real", 0.5)
    conf = build(RealConfig, {"compare_normalisations": ["none"]})
    comp = illumination_comparison(
        conf, read_manifest(tiny_features), tiny_features, tmp_path / "data", ["kitti_real"], {"kitti_real": "real"}
    )
    assert comp["methods"] == ["none", "auto"] and comp["preset"] == "auto" and comp["feature_preset"] == "sift"
    real = comp["sets"]["kitti_real"]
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
            ["kitti_real"],
            {},
        )
        is None
    )


def _report_config(**fields):
    """The packaged report config with ``fields`` replaced."""
    from pipelines.report.config import load_report_config

    return dataclasses.replace(load_report_config("report"), **fields)


def _cells_for(methods, trains, tests, seqs_per_test=2):
    """Cells scored on constructed trajectories: a straight part and a left turn; each method
    overshoots every step by its own factor, more on the ``*_night`` sets."""
    import numpy as np

    from core.geometry import compose_relative
    from pipelines.report.scoring import Cell, score

    rel = np.zeros((40, 6))
    rel[:, 2] = 1.0
    rel[20:30, 4] = np.radians(1.0)  # 10 °/s at 10 Hz
    gt = compose_relative(rel)
    stamps = np.arange(41) * 0.1
    cells = []
    for k, m in enumerate(methods):
        for tr in trains:
            for te in tests:
                over = 0.01 * (k + 1) * (2.0 if te.endswith("_night") else 1.0)
                est_rel = rel.copy()
                est_rel[:, 2] *= 1.0 + over
                rows = [
                    {
                        "sequence": f"{te}/{i:02d}",
                        "pairs": 40,
                        "ms_per_frame": 0.5 + k,
                        **score(gt, compose_relative(est_rel), stamps, 2.0),
                    }
                    for i in range(seqs_per_test)
                ]
                cells.append(Cell(m, tr, te, "real" if te.startswith("kitti") else "synthetic", rows))
    return cells


def test_the_paper_tables_render():
    import pytest

    from pipelines.report.html_page import render_html
    from pipelines.report.markdown import render_markdown
    from pipelines.report.paper import paper_sections
    from pipelines.report.results import ReportResults
    from pipelines.report.tables import COST_TITLE, DAY_NIGHT_TITLE, PAPER_TITLE, SUBSETS_TITLE, paper_rows, subset_rows

    methods = ["pairvo_lstm", "geometric", "cnn_vo"]  # any configured method, none hard-coded
    trains = ["open_road", "park", "all"]
    tests = ["open_road", "park", "open_road_night", "kitti_real"]
    cells = [c.to_dict() for c in _cells_for(methods, trains, tests)]
    assert cells[0]["t_rmse_pct"] == pytest.approx(1.0, rel=1e-6)  # pooled over both sequences
    assert cells[0]["motion_subsets"]["turning"]["n_pairs"] == 2 * 10
    conf = _report_config(
        methods=methods,
        train_scenarios=trains,
        turn_threshold_deg_s=2.0,
        paired_routes={"open_road_night": "open_road", "absent_night": "open_road"},
    )
    results = {
        "generated": "now",
        "feature_preset": "sift",
        "wall_time_s": 1.0,
        "goals": [],
        "notes": [],
        "methods": {m: {"oracle": False, "description": m} for m in methods},
        "generalization_ate": {},
        "test_sets": {
            t: {
                "data": "real" if t.startswith("kitti") else "synthetic",
                "sequences": [f"{t}/00", f"{t}/01"],
                "pairs": 80,
            }
            for t in tests
        },
        "cells": cells,
    }
    results = ReportResults.from_dict(results)
    costs = {
        "pairvo_lstm": {
            "all": {
                "parameters": 207783,
                "macs_per_pair": 1000,
                "passes_per_pair": 1.0,
                "train_wall_time_s": 30.6,
                "uses_feature_stage": True,
            }
        },
        "cnn_vo": {
            "all": {
                "parameters": 5,
                "macs_per_pair": 10,
                "passes_per_pair": 2.0,
                "train_wall_time_s": None,
                "uses_feature_stage": False,
            }
        },
    }
    timing = {"set": "kitti_real", "frames": 51, "seconds": 2.55, "ms_per_frame": 50.0, "feature_preset": "sift"}
    sections = paper_sections(results, conf, "all", costs, timing)
    results = dataclasses.replace(results, **sections)
    # Tables 1–3: one row per test set × sequence, in-scenario models, model_from for the real set,
    # the day route's models for the paired night set
    rows = sections["paper_by_sequence"]["rows"]
    assert [(r["test"], r["train"]) for r in rows[::2]] == [
        ("open_road", "open_road"),
        ("park", "park"),
        ("open_road_night", "open_road"),
        ("kitti_real", "all"),
    ]
    assert rows[0]["methods"]["geometric"]["t_rmse_pct"] == pytest.approx(2.0, rel=1e-6)
    header, table_rows = paper_rows(results)
    assert header[3:5] == ["pairvo_lstm t [%]", "pairvo_lstm r [°]"] and len(header) == 3 + 2 * len(methods)
    assert table_rows[0][:3] == ["open_road (synthetic)", "open_road/00", "open_road"] and table_rows[0][3] == "1.00"
    # straight / turning: 30 and 10 pairs per sequence
    sub = sections["motion_subsets"]
    assert sub["turn_threshold_deg_s"] == 2.0
    assert sub["sets"]["park"]["pairs"] == {"straight": 60, "turning": 20}
    assert sub["sets"]["park"]["methods"]["cnn_vo"]["turning"]["t_rmse_pct"] == pytest.approx(3.0, rel=1e-6)
    header, srows = subset_rows(results)
    assert [r[1] for r in srows[:2]] == ["straight: 60", "turning: 20"] and len(srows) == 2 * len(tests)
    # day → night: only the pair whose both sets exist; night − day of translation % is the extra overshoot
    dn = sections["day_night"]
    assert list(dn) == ["open_road_night"] and dn["open_road_night"]["model_from"] == "open_road"
    g = dn["open_road_night"]["methods"]["geometric"]
    assert g["night_minus_day"]["t_rmse_pct"] == pytest.approx(2.0, rel=1e-6)
    assert g["night_over_day"]["t_rmse_pct"] == pytest.approx(2.0, rel=1e-6) and g["night_own_model"] is None
    # cost: from cost() where given, "–" otherwise; the feature stage counts for pairvo only here
    cost = sections["cost"]["methods"]
    assert cost["pairvo_lstm"]["total_ms_per_frame"] == pytest.approx(50.5)
    assert cost["cnn_vo"]["feature_ms_per_frame"] is None and cost["cnn_vo"]["macs_per_pair_spent"] == 20.0
    assert cost["geometric"]["parameters"] is None and cost["geometric"]["feature_ms_per_frame"] == 50.0
    md = render_markdown(results)
    for title in (PAPER_TITLE, SUBSETS_TITLE, f"{DAY_NIGHT_TITLE}: open_road → open_road_night", COST_TITLE):
        assert f"## {title}" in md
    assert "| pairvo_lstm | matched pairs (feature dataset) | 207,783 | 1,000 | 30.6 | 0.50 | 50.0 | 50.5 |" in md
    page = render_html(results)
    assert html.escape(PAPER_TITLE) in page and COST_TITLE in page and "<td>turning: 20</td>" in page
    # no pairing configured (or its sets absent): the day → night table is simply omitted
    results = dataclasses.replace(
        results, **paper_sections(results, dataclasses.replace(conf, paired_routes={}), "all", costs, timing)
    )
    assert results.day_night == {} and DAY_NIGHT_TITLE not in render_markdown(results)
    json.dumps(results.to_dict())  # results.json stays plain JSON


def test_report_config_knows_every_baseline_and_the_new_keys(tmp_path):
    import pytest
    import yaml

    import configs
    from core.errors import ConfigError
    from pipelines.baselines import BaselineKind
    from pipelines.report.config import known_methods, load_report_config

    assert set(known_methods()) == {"pairvo_lstm", *(k.value for k in BaselineKind)}
    conf = load_report_config("report")
    assert conf.paired_routes == {} and conf.turn_threshold_deg_s == 2.0
    bad = {**yaml.safe_load(configs.config_path(None, "report").read_text()), "paired_routes": ["open_road"]}
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(bad))
    with pytest.raises(ConfigError, match="paired_routes"):
        load_report_config(tmp_path / "r.yaml")
    (tmp_path / "t.yaml").write_text(yaml.safe_dump({**bad, "paired_routes": {}, "turn_threshold_deg_s": 0}))
    with pytest.raises(ConfigError, match="turn_threshold"):
        load_report_config(tmp_path / "t.yaml")


def test_a_paired_night_set_is_tested_when_the_dataset_holds_it():
    from pipelines.report.grid import test_scenarios_of

    manifest = {
        "sequences": [
            {"scenario": "open_road", "split": "test"},
            {"scenario": "open_road_night", "split": "test"},
            {"scenario": "park_night", "split": "train"},
        ]
    }
    conf = _report_config(
        test_scenarios=["open_road", "park"], paired_routes={"open_road_night": "open_road", "park_night": "park"}
    )
    assert test_scenarios_of(conf, manifest) == ["open_road", "park", "open_road_night"]
    assert test_scenarios_of(_report_config(test_scenarios=["open_road"], paired_routes={}), manifest) == ["open_road"]
