"""scenario_report's paper tables (per sequence, motion subsets, day → night, cost) and the report
config keys they read (paired night routes, the turn threshold)."""

import dataclasses
import html
import json


def _report_config(**fields):
    """The packaged report config with ``fields`` replaced."""
    from pairvo.pipelines.report.config import load_report_config

    return dataclasses.replace(load_report_config("report"), **fields)


def _cells_for(methods, trains, tests, seqs_per_test=2):
    """Cells scored on constructed trajectories: a straight part and a left turn; each method
    overshoots every step by its own factor, more on the ``*_night`` sets."""
    import numpy as np

    from pairvo.core.geometry import compose_relative
    from pairvo.pipelines.report.scoring import Cell, score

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

    from pairvo.pipelines.report.html_page import render_html
    from pairvo.pipelines.report.markdown import render_markdown
    from pairvo.pipelines.report.paper import paper_sections
    from pairvo.pipelines.report.results import ReportResults
    from pairvo.pipelines.report.tables import (
        COST_TITLE,
        DAY_NIGHT_TITLE,
        PAPER_TITLE,
        SUBSETS_TITLE,
        paper_rows,
        subset_rows,
    )

    methods = ["pairvo_lstm", "geometric", "cnn_vo"]  # any configured method, none hard-coded
    trains = ["open_road", "park", "all"]
    tests = ["open_road", "park", "open_road_night", "kitti_06"]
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
    timing = {"set": "kitti_06", "frames": 51, "seconds": 2.55, "ms_per_frame": 50.0, "feature_preset": "sift"}
    sections = paper_sections(results, conf, "all", costs, timing)
    results = dataclasses.replace(results, **sections)
    # Tables 1–3: one row per test set × sequence, in-scenario models, model_from for the real set,
    # the day route's models for the paired night set
    rows = sections["paper_by_sequence"]["rows"]
    assert [(r["test"], r["train"]) for r in rows[::2]] == [
        ("open_road", "open_road"),
        ("park", "park"),
        ("open_road_night", "open_road"),
        ("kitti_06", "all"),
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

    from pairvo import configs
    from pairvo.core.errors import ConfigError
    from pairvo.pipelines.baselines import BaselineKind
    from pairvo.pipelines.report.config import known_methods, load_report_config

    assert set(known_methods()) == {"pairvo_lstm", "pairvo_shipped", *(k.value for k in BaselineKind)}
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
    from pairvo.pipelines.report.grid import test_scenarios_of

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
