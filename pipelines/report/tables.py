"""The report's tables as rows of text, built once from the results object for both renderers
(:mod:`pairvo.pipelines.report.markdown`, :mod:`pairvo.pipelines.report.html_page`): each a :class:`Table`."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pairvo.core.metrics import MIN_STEP_M, MOTION_TYPES, TURN_THRESHOLD_DEG_S
from pairvo.core.scenarios import TRAIN_SCENARIOS
from pairvo.pipelines.report.data import NA
from pairvo.pipelines.report.paper import DAY_NIGHT_KEYS
from pairvo.pipelines.report.results import ReportResults
from pairvo.pipelines.report.road_cue import CUE_COLUMNS


class Table(NamedTuple):
    title: str
    header: list[str]
    rows: list[list[str]]
    caption: str | None = None


#: the train × test matrices: (cell key, title)
MATRICES = [
    ("ate_se3_m", "Metric ATE, SE(3) alignment [m]"),
    ("ate_sim3_m", "ATE after Sim(3) alignment [m]"),
    ("drift_pct", "Final drift, anchored at the first GT pose, no alignment [% of GT distance]"),
    ("speed_rmse_mps", "Speed RMSE [m/s]"),
    ("t_err_pct", "KITTI t_err [%] (paths ≥ 100 m)"),
    ("r_err_deg_per_100m", "KITTI r_err [°/100 m]"),
    ("t_rmse_pct", "Paper: RMSE of translation per pair [%]"),
    ("r_rmse_deg", "Paper: RMSE of rotation per pair [°]"),
    ("ms_per_frame", "Runtime per frame [ms] (prediction only)"),
]
PAPER_TITLE = "The paper's figures per sequence: RMSE of translation [%] and rotation [°] (in-scenario models)"
SUBSETS_TITLE = "Straight and turning pairs: RMSE of translation [%] and rotation [°]"
DAY_NIGHT_TITLE = "Day → night on the same route"
COST_TITLE = "Cost per method"
ILLUMINATION_TITLE = "Illumination: frames by normalisation, matches and PSC inliers per pair"
COMPARISON_TITLE = "Illumination normalisation compared (real and derived sets)"
ROAD_CUE_TITLE = "Road cue on the real clips: camera height × cue step / true step"


def fmt(v, digits=3) -> str:
    """A number with ``digits`` decimals; "–" for none or not finite."""
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{v:.{digits}f}"


def fmt_int(v) -> str:
    """A count with thousands separators; "–" for none."""
    return "–" if v is None else f"{int(round(float(v))):,}"


def method_rows(results: ReportResults) -> list[list[str]]:
    """The Methods table: method, description."""
    return [[m, v.get("description", "")] for m, v in results.methods.items()]


def generalization_rows(results: ReportResults) -> list[list[str]]:
    """The generalization figure per method."""
    return [[m, fmt(v)] for m, v in results.generalization_ate.items()]


def matrix_rows(results: ReportResults, key: str) -> tuple[list[str], list[list[str]]]:
    """One train × test matrix of cell figure ``key``: a row per method × train scenario."""
    tests = list(results.test_sets)
    header = ["method", "train"] + [f"{t} ({results.test_sets[t]['data']})" for t in tests]
    rows = []
    for m in results.methods:
        trains = sorted(
            {c["train"] for c in results.cells if c["method"] == m},
            key=lambda t: TRAIN_SCENARIOS.index(t) if t in TRAIN_SCENARIOS else 9,
        )
        for tr in trains:
            vals = {c["test"]: c[key] for c in results.cells if c["method"] == m and c["train"] == tr}
            rows.append(
                [m + (" (oracle)" if results.methods[m]["oracle"] else ""), tr] + [fmt(vals.get(t)) for t in tests]
            )
    return header, rows


def paper_rows(results: ReportResults) -> tuple[list[str], list[list[str]]]:
    """Tables 1–3 of the seed: one row per test set × sequence, translation % and rotation ° per method."""
    methods = list(results.methods)
    header = ["test set", "sequence", "models from"] + [f"{m} {u}" for m in methods for u in ("t [%]", "r [°]")]
    rows = []
    for r in (results.paper_by_sequence or {}).get("rows", []):
        vals = []
        for m in methods:
            v = r["methods"].get(m) or {}
            vals += [fmt(v.get("t_rmse_pct"), 2), fmt(v.get("r_rmse_deg"), 3)]
        rows.append([f"{r['test']} ({r['data']})", r["sequence"], r["train"]] + vals)
    return header, rows


def subset_rows(results: ReportResults) -> tuple[list[str], list[list[str]]]:
    """One row per test set × motion type, translation % and rotation ° per method."""
    methods = list(results.methods)
    header = ["test set", "pairs", "models from"] + [f"{m} {u}" for m in methods for u in ("t [%]", "r [°]")]
    rows = []
    for test, v in ((results.motion_subsets or {}).get("sets") or {}).items():
        for kind in MOTION_TYPES:
            vals = []
            for m in methods:
                f = (v["methods"].get(m) or {}).get(kind) or {}
                vals += [fmt(f.get("t_rmse_pct"), 2), fmt(f.get("r_rmse_deg"), 3)]
            rows.append([f"{test} ({v['data']})", f"{kind}: {v['pairs'].get(kind, 0)}", v["train"]] + vals)
    return header, rows


def _paper_caption(results: ReportResults) -> str:
    assert results.paper_by_sequence is not None  # captioned only when the results hold the table
    return (
        "The paper's figures per pair T_i⁻¹T_{i+1}, metric (no alignment, scale as estimated): "
        "translation 100 · ‖t_est − t_gt‖ / ‖t_gt‖ (pairs of at least "
        f"{(results.motion_subsets or {}).get('min_step_m', MIN_STEP_M):g} m), rotation "
        "angle(R_estᵀ R_gt), each an RMSE over the sequence's pairs. Models: "
        + results.paper_by_sequence["model"]
        + "."
    )


def _subsets_caption(results: ReportResults) -> str:
    ms = results.motion_subsets or {}
    return (
        f"A pair turns when the ground truth's yaw change over the pair, divided by its dt, exceeds "
        f"{ms.get('turn_threshold_deg_s', TURN_THRESHOLD_DEG_S):g} °/s (turn_threshold_deg_s); the others are "
        "straight. RMSE over the subset's pairs of all the test set's sequences; translation skips pairs "
        f'shorter than {ms.get("min_step_m", MIN_STEP_M):g} m. "–": no such pair.'
    )


def day_night_rows(entry: dict) -> tuple[list[str], list[list[str]]]:
    """One paired route's day → night table: a row per method × figure."""
    header = [
        "method",
        "figure",
        f"day ({entry['day']})",
        f"night ({entry['night']})",
        "night − day",
        "night / day",
        f"night, {entry['night_model_from']} model" if entry.get("night_model_from") else "night, night model",
    ]
    rows = []
    for m, fig in entry["methods"].items():
        for k, label in DAY_NIGHT_KEYS:
            own = fig.get("night_own_model") or {}
            rows.append(
                [
                    m,
                    label,
                    fmt(fig["day"][k]),
                    fmt(fig["night"][k]),
                    fmt(fig["night_minus_day"][k]),
                    fmt(fig["night_over_day"][k], 2),
                    fmt(own.get(k)),
                ]
            )
    return header, rows


def _day_night_caption(entry: dict) -> str:
    own = entry.get("night_model_from")
    return (
        f"{entry['night']} renders the route of {entry['day']} at night. Day and night columns use the models "
        f"trained on {entry['model_from']} (day) on both; degradation is night − day and night / day. "
        + (
            f"The last column scores the night set with the models trained on {own}."
            if own
            else "No night model was trained, so the last column is empty."
        )
    )


def cost_rows(results: ReportResults) -> tuple[list[str], list[list[str]]]:
    """The cost table: a row per method."""
    cost = results.cost or {}
    header = [
        "method",
        "input",
        "parameters (trainable)",
        "MACs / pair (network)",
        "training wall time [s]",
        "prediction [ms / frame]",
        "feature stage [ms / frame]",
        "total [ms / frame]",
    ]
    rows = []
    for m, c in (cost.get("methods") or {}).items():
        rows.append(
            [
                m,
                c.get("input") or ("matched pairs (feature dataset)" if c.get("uses_feature_stage") else "–"),
                fmt_int(c.get("parameters")),
                fmt_int(c.get("macs_per_pair_spent")),
                fmt(c.get("train_wall_time_s"), 1),
                fmt(c.get("ms_per_frame"), 2),
                fmt(c.get("feature_ms_per_frame"), 1),
                fmt(c.get("total_ms_per_frame"), 1),
            ]
        )
    return header, rows


def _cost_caption(results: ReportResults) -> str:
    cost = results.cost or {}
    fs = cost.get("feature_stage") or {}
    timing = (
        f"the streaming feature stage (pairvo.features.pair.PairStream, preset {fs.get('feature_preset')}) timed once "
        f"on {fs.get('set')} ({fs.get('frames')} frames, decoding excluded), {fs.get('ms_per_frame', 0.0):.1f} ms "
        "per frame, counted for every method that reads matched pairs"
        if fs
        else "the feature stage was not timed in this run"
    )
    return (
        "Parameters: trainable weights as each method's cost() counts them (a rule's fitted constants, such as "
        "geometric's mean speed, count; pairvo_lstm's from its run's summary.json). MACs: "
        "multiply-accumulates of the network for one pair, counted from the layer shapes (convolutions, linear "
        "layers, recurrent gates; not the feature stage, RANSAC or image decoding), times the passes a method "
        "spends per pair (cnn_bilstm_vo's overlapping windows). Training wall time: fitting the "
        f"{cost.get('model_from')} model on this machine (recorded when it was trained; reused models keep "
        "theirs). Prediction: each method's own time per frame pair in this run, averaged over every test set; "
        f'feature stage: {timing}; total: the two added. "–": not applicable or not recorded.'
    )


def illumination_rows(illumination: dict[str, dict]) -> tuple[list[str], list[list[str]]]:
    """The Illumination table from results.json's ``illumination``: test set, frames, one share
    column per normalisation, medians."""
    ill = illumination or {}
    seen = {k for v in ill.values() for k in v["normalisation"]}
    methods = sorted(seen - {NA, "none"}, key=str)
    methods = (["none"] if "none" in seen else []) + methods + ([NA] if NA in seen else [])
    header = (
        ["test set", "frames"]
        + [f"norm {m} [%]" for m in methods]
        + ["median matches / pair", "median PSC inliers / pair"]
    )
    rows = []
    for name, v in ill.items():
        rows.append(
            [f"{name} ({v['data']})", str(v["frames"])]
            + [fmt(100.0 * v["normalisation"].get(m, 0.0), 0) for m in methods]
            + [fmt(v["median_n_matches"], 1), fmt(v["median_n_psc_inliers"], 1)]
        )
    return header, rows


def comparison_rows(comparison: dict) -> tuple[list[str], list[list[str]]]:
    """The comparison table from results.json's ``illumination_comparison``: one row per real /
    derived test set × normalisation method."""
    comp = comparison or {}
    header = [
        "test set",
        "normalisation",
        "median matches / pair",
        "median E inliers / pair",
        "pairs not OK",
        "median rot err [°]",
        "median dir err [°]",
        "frames normalised [%]",
        "drift, true step [%]",
    ]
    rows = []
    for name, v in (comp.get("sets") or {}).items():
        for method, m in v["methods"].items():
            rows.append(
                [
                    f"{name} ({v['data']})",
                    method + (" (preset)" if method == comp.get("preset") else ""),
                    fmt(m["median_n_matches"], 1),
                    fmt(m["median_n_ransac_inliers"], 1),
                    f"{m['pairs_not_ok']} / {m['pairs']}",
                    fmt(m["median_rot_err_deg"], 3),
                    fmt(m["median_tdir_err_deg"], 2),
                    fmt(100.0 * m["share_frames_normalised"], 0),
                    fmt(m["drift_true_step_pct"], 2),
                ]
            )
    return header, rows


def _comparison_caption(comparison: dict) -> str:
    comp = comparison or {}
    return (
        f"Each real / derived test set streamed through the feature stage (pairvo.features.pair.PairStream) once per "
        f"normalisation, everything else as the feature dataset's preset ({comp.get('feature_preset')}; its own "
        f'setting is marked "(preset)"); {comp.get("seconds", 0.0):.0f} s in all. Medians per pair; E inliers: '
        "the essential matrix's RANSAC inliers; rotation and translation-direction error of each pair's E motion "
        "against the ground truth; frames normalised: the share given anything but none. Drift: each pair's E "
        "rotation and direction times the true step length, composed from the first true pose, no alignment, "
        "final position error in % of the true distance; a pair without an E pose (not OK) counts as zero "
        "rotation and straight ahead, as a plain geometric VO with no motion model would (the geometric "
        "baselines above carry the previous pair's motion instead). A method that normalised every frame as "
        "another did has that method's numbers (auto is none in daylight)."
    )


def road_cue_rows(road_cue: dict) -> tuple[list[str], list[list[str]]]:
    """The road-cue table from results.json's ``road_cue``: one row per real clip, the per-pair
    and the fused cue's median ratio and median |ratio − 1|."""
    header = ["test set", "pairs"] + [
        f"{column} {figure}"
        for column in CUE_COLUMNS
        for figure in ("pairs with a cue", "median ratio", "median |ratio − 1|")
    ]
    rows = []
    for name, v in (road_cue or {}).items():
        cells = []
        for column in CUE_COLUMNS:
            s = v.get(column) or {}
            cells += [str(s.get("pairs", 0)), fmt(s.get("median_ratio")), fmt(s.get("median_abs_error"))]
        rows.append([f"{name} ({v['data']})", str(v["pairs"])] + cells)
    return header, rows


def _road_cue_caption(road_cue: dict) -> str:
    heights = sorted({v["camera_height_m"] for v in (road_cue or {}).values()})
    return (
        f"Each real clip's road cue in metres: {', '.join(f'{h:g}' for h in heights)} m (real.camera_height_m) × "
        "the cue's step / the true step, over the clip's pairs where the cue is finite and positive, from the "
        "clip's own feature tables (real data). road_step: the road plane under the camera, pair by pair; "
        "road_step_fused: that cue fused with the scale carried through tracked points (the step "
        "ground_plane_tracked and the LSTM's prior take). 1 is a cue that is metric once multiplied by the "
        'camera height. "–": no pair with a cue.'
    )


def data_tables(results: ReportResults) -> list[Table]:
    """Every data table the results hold, in the report's order: the matrices, the paper-shaped
    tables, the illumination table, the normalisation comparison and the real clips' road cue."""
    out = [Table(title, *matrix_rows(results, key)) for key, title in MATRICES]
    if results.paper_by_sequence:
        out.append(Table(PAPER_TITLE, *paper_rows(results), _paper_caption(results)))
    if results.motion_subsets:
        out.append(Table(SUBSETS_TITLE, *subset_rows(results), _subsets_caption(results)))
    for night, entry in (results.day_night or {}).items():
        out.append(
            Table(f"{DAY_NIGHT_TITLE}: {entry['day']} → {night}", *day_night_rows(entry), _day_night_caption(entry))
        )
    if results.cost:
        out.append(Table(COST_TITLE, *cost_rows(results), _cost_caption(results)))
    if results.illumination:
        out.append(Table(ILLUMINATION_TITLE, *illumination_rows(results.illumination)))
    if results.illumination_comparison:
        out.append(
            Table(
                COMPARISON_TITLE,
                *comparison_rows(results.illumination_comparison),
                _comparison_caption(results.illumination_comparison),
            )
        )
    if results.road_cue:
        out.append(Table(ROAD_CUE_TITLE, *road_cue_rows(results.road_cue), _road_cue_caption(results.road_cue)))
    return out
