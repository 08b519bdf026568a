"""The paper-shaped sections of results.json, from the grid's cells: ``paper_by_sequence`` (the
seed's Tables 1–3), ``motion_subsets`` (straight and turning pairs), ``day_night`` (each paired
route) and ``cost`` (each method's, and the feature stage's)."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from pairvo.core.metrics import MIN_STEP_M, MOTION_TYPES
from pairvo.pipelines.report.config import ReportConfig
from pairvo.pipelines.report.methods import FEATURE_STAGE_METHODS
from pairvo.pipelines.report.results import ReportResults

logger = logging.getLogger("pairvo.report")

#: the figures the day → night table compares
DAY_NIGHT_KEYS = (
    ("t_rmse_pct", "translation RMSE [%]"),
    ("r_rmse_deg", "rotation RMSE [°]"),
    ("ate_se3_m", "metric ATE, SE(3) [m]"),
    ("drift_pct", "drift [%]"),
)


def paired_routes(config: ReportConfig, test_sets) -> dict[str, str]:
    """``paired_routes`` {night test set: day test set} where both test sets exist."""
    assert config.paired_routes is not None  # ReportConfig.__post_init__ fills it
    return {n: d for n, d in config.paired_routes.items() if n in test_sets and d in test_sets}


def model_for(test: str, config: ReportConfig, model_from_real: str) -> str:
    """The train scenario whose models score ``test`` in the paper's tables: its own (in-scenario),
    else the day route's of a paired night set, else ``real.model_from``."""
    trains = config.train_scenarios
    if test in trains:
        return test
    assert config.paired_routes is not None  # ReportConfig.__post_init__ fills it
    day = config.paired_routes.get(test)
    if day in trains:
        return day
    return model_from_real


def _by_sequence_and_subsets(
    results: ReportResults, config: ReportConfig, cells: dict, model_from_real: str
) -> tuple[list[dict], dict]:
    methods = list(config.methods)
    rows, subsets = [], {}
    for test, info in results.test_sets.items():
        train = model_for(test, config, model_from_real)
        per_seq = {
            m: {s["sequence"]: s for s in cells[(m, train, test)]["sequences"]}
            for m in methods
            if (m, train, test) in cells
        }
        for seq in info["sequences"]:
            any_row: dict = next((v[seq] for v in per_seq.values() if seq in v), {})
            rows.append(
                {
                    "test": test,
                    "data": info["data"],
                    "sequence": seq,
                    "train": train,
                    "pairs": any_row.get("pairs"),
                    "methods": {
                        m: {k: v[seq].get(k) for k in ("t_rmse_pct", "r_rmse_deg")}
                        for m, v in per_seq.items()
                        if seq in v
                    },
                }
            )
        first = next((cells[(m, train, test)] for m in methods if (m, train, test) in cells), None)
        subsets[test] = {
            "data": info["data"],
            "train": train,
            "pairs": {k: (first["motion_subsets"][k]["n_pairs"] if first else 0) for k in MOTION_TYPES},
            "methods": {
                m: {k: cells[(m, train, test)]["motion_subsets"][k] for k in MOTION_TYPES}
                for m in methods
                if (m, train, test) in cells
            },
        }
    return rows, subsets


def _day_night(results: ReportResults, config: ReportConfig, cells: dict) -> dict:
    trains = config.train_scenarios
    day_night = {}
    for night, day in paired_routes(config, results.test_sets).items():
        if day not in trains:
            logger.warning(
                "paired_routes %s → %s: no model trained on %s, the day → night table is omitted", night, day, day
            )
            continue
        own = night if night in trains else ("night" if "night" in trains else None)
        entry: dict[str, Any] = {"day": day, "night": night, "model_from": day, "night_model_from": own, "methods": {}}
        for m in config.methods:
            d, n = cells.get((m, day, day)), cells.get((m, day, night))
            if d is None or n is None:
                continue
            o = cells.get((m, own, night)) if own else None
            fig: dict[str, Any] = {
                "day": {k: d.get(k) for k, _ in DAY_NIGHT_KEYS},
                "night": {k: n.get(k) for k, _ in DAY_NIGHT_KEYS},
            }
            fig["night_minus_day"] = {
                k: None if fig["day"][k] is None or fig["night"][k] is None else fig["night"][k] - fig["day"][k]
                for k, _ in DAY_NIGHT_KEYS
            }
            fig["night_over_day"] = {
                k: None if not fig["day"][k] or fig["night"][k] is None else fig["night"][k] / fig["day"][k]
                for k, _ in DAY_NIGHT_KEYS
            }
            fig["night_own_model"] = None if o is None else {k: o.get(k) for k, _ in DAY_NIGHT_KEYS}
            entry["methods"][m] = fig
        day_night[night] = entry
    return day_night


def _cost(
    results: ReportResults, config: ReportConfig, model_from_real: str, costs: dict | None, feature_timing: dict | None
) -> dict:
    cost: dict[str, Any] = {"model_from": model_from_real, "feature_stage": feature_timing, "methods": {}}
    feature_ms = None if not feature_timing else feature_timing.get("ms_per_frame")
    for m in config.methods:
        by_train = (costs or {}).get(m, {})
        c = {
            "parameters": None,
            "macs_per_pair": None,
            "passes_per_pair": None,
            "train_wall_time_s": None,
            "input": None,
            **(by_train.get(model_from_real) or next(iter(by_train.values()), None) or {}),
        }
        ms = [x["ms_per_frame"] for x in results.cells if x["method"] == m and x.get("ms_per_frame") is not None]
        c["ms_per_frame"] = float(np.mean(ms)) if ms else None
        uses = c.get("uses_feature_stage", m in FEATURE_STAGE_METHODS)
        c["uses_feature_stage"] = bool(uses)
        c["feature_ms_per_frame"] = feature_ms if uses else None
        c["total_ms_per_frame"] = (
            None
            if c["ms_per_frame"] is None or (uses and feature_ms is None)
            else c["ms_per_frame"] + (feature_ms if uses else 0.0)
        )
        macs, passes = c.get("macs_per_pair"), c.get("passes_per_pair")
        c["macs_per_pair_spent"] = None if macs is None else float(macs) * float(passes or 1.0)
        c["by_train"] = {t: v.get("train_wall_time_s") for t, v in by_train.items()}
        cost["methods"][m] = c
    return cost


def paper_sections(
    results: ReportResults,
    config: ReportConfig,
    model_from_real: str,
    costs: dict | None = None,
    feature_timing: dict | None = None,
) -> dict:
    """results.json's ``paper_by_sequence``, ``motion_subsets``, ``day_night`` and ``cost`` (keyword
    arguments of :class:`~pairvo.pipelines.report.results.ReportResults`), from ``results.cells``.

    ``costs``: {method: {train scenario: :func:`~pairvo.pipelines.report.methods.method_cost`}};
    ``feature_timing``: :func:`~pairvo.pipelines.report.data.feature_stage_timing`."""
    cells = {(c["method"], c["train"], c["test"]): c for c in results.cells}
    rows, subsets = _by_sequence_and_subsets(results, config, cells, model_from_real)
    return {
        "paper_by_sequence": {
            "model": "in-scenario (the test set's own scenario; a paired night set without "
            "its own model: its day route's; real and derived sets: "
            f"real.model_from = {model_from_real})",
            "rows": rows,
        },
        "motion_subsets": {
            "turn_threshold_deg_s": config.turn_threshold_deg_s,
            "min_step_m": MIN_STEP_M,
            "sets": subsets,
        },
        "day_night": _day_night(results, config, cells),
        "cost": _cost(results, config, model_from_real, costs, feature_timing),
    }
