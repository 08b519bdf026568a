"""``scenario-report``: every method trained on every scenario, scored on every scenario and on
real KITTI — the generalization report.

Library entry point: :func:`scenario_report` (config in, ``report.html`` out; also ``report.md``
and ``results.json`` beside it). It trains what is missing (every trained artefact is keyed by
a fingerprint and reused), prepares the real test data (the KITTI 06 clip resized to the
renderer's resolution, and its derived-night copies: ``kitti_derived_night_dim``, darkened
uniformly, and ``kitti_derived_night_lit``, lit by headlights and street lamps; see
:mod:`pipelines.report.derived`), then evaluates:

* rows: method × train scenario (``open_road``, ``park``, ``night``, ``all``);
* columns: the synthetic test split of each scenario, ``kitti_real``, ``kitti_derived_night_dim``
  and ``kitti_derived_night_lit``.

It also tabulates the illumination normalisation each test set's frames got and their median
match and PSC-inlier counts per pair, and compares normalisations (``real.compare_normalisations``:
raw frames, ``auto``, ...) on the real and derived sets through the streaming feature stage
(:func:`pipelines.report.illumination.compare_normalisations`).

The paper-shaped tables (:func:`paper_sections`; results.json ``paper_by_sequence``,
``motion_subsets``, ``day_night``, ``cost``): the paper's per-pair RMSE of translation [%] and
rotation [°] (:func:`core.metrics.paper_errors`) per test set × sequence with in-scenario
models; the same on straight and turning pairs (``turn_threshold_deg_s``); day → night on the
same route for each ``paired_routes`` entry {night set: day set} whose sets both exist; and each
method's cost (its ``cost()``, and the feature stage timed here on the real clip).

Every number carries the kind of its test data: ``synthetic``, ``real`` or ``derived``.
"""
from __future__ import annotations

import argparse
import base64
import copy
import html
import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from pipelines.common import guards
from pipelines.common.cli import run as run_cli
from pipelines.common.cli import setup_logging
from pipelines.report.derived import NIGHT_VARIANTS
from core.errors import ConfigError, InputError
from core.geometry import compose_relative
from core.metrics import (MIN_STEP_M, MOTION_TYPES, TURN_THRESHOLD_DEG_S, Alignment, PaperErrors, align, ate_errors,
                      evaluate_poses)

logger = logging.getLogger("pairvo.report")

REPO = Path(__file__).resolve().parents[1]
SYNTHETIC_SCENARIOS = ("open_road", "park", "night")
#: the real test sets and the kind of their data: the clip, and one derived copy per night variant
REAL_SETS = {"kitti_real": "real", **{f"kitti_{v}": "derived" for v in NIGHT_VARIANTS}}
HEADLINE = ("ate_se3_m", "ate_sim3_m", "drift_pct", "speed_rmse_mps", "t_err_pct", "r_err_deg_per_100m",
            "ms_per_frame")


def _resolve(base: Path, value: str | os.PathLike) -> Path:
    p = Path(value)
    return p if p.is_absolute() else (base / p)


def load_report_config(path: str | os.PathLike) -> dict:
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "report config not found")
    try:
        conf = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise InputError(path, f"invalid YAML: {exc}") from None
    if not isinstance(conf, dict):
        raise InputError(path, "expected a mapping at the top level")
    for key in ("features", "runs", "train_scenarios", "test_scenarios", "methods"):
        if key not in conf:
            raise InputError(path, f"missing key {key!r}")
    known = known_methods()
    unknown = set(conf["methods"]) - set(known)
    if unknown:
        raise ConfigError(f"{path}: unknown method(s) {sorted(unknown)}, expected some of {sorted(known)}")
    paired = conf.get("paired_routes") or {}
    if not isinstance(paired, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in paired.items()):
        raise ConfigError(f"{path}: paired_routes must map a night test set to its day test set, got {paired!r}")
    conf["_dir"] = str(Path.cwd())
    return conf


# ---------------------------------------------------------------- methods


class LstmMethod:
    """pairvo: the LSTM over matched-pair sentences (its own run folder per train scenario)."""

    name, oracle = "pairvo_lstm", False

    def __init__(self, run_dir: Path):
        from models.train import load_model

        self.run_dir = run_dir
        self.net, self.meta = load_model(run_dir)

    def predict(self, seq) -> np.ndarray:
        from models.train import predict_sequence

        budget = self.meta["feature_spec"]["tokens_per_pair"]
        if seq.tensors.tokens.shape[1] != budget:
            raise ConfigError(f"{self.run_dir}: the model reads {budget} tokens per pair, the report loaded "
                              f"{seq.tensors.tokens.shape[1]}; give every scenario config the same tokens_per_pair")
        return predict_sequence(self.net, seq.tensors)

    def cost(self) -> dict:
        """Parameters and training wall time from the run's summary.json, and the network's MACs for
        one pair of ``tokens_per_pair`` tokens (``pipelines.baselines.common``'s counter; None
        without it). The feature stage is not included (the report times it separately)."""
        summary = {}
        try:
            summary = json.loads((self.run_dir / "summary.json").read_text())
        except (OSError, ValueError):
            pass
        params = summary.get("parameters")
        if params is None:
            params = int(sum(p.numel() for p in self.net.parameters() if p.requires_grad))
        return {"parameters": params, "macs_per_pair": lstm_macs_per_pair(self.net, self.meta),
                "passes_per_pair": 1.0, "train_wall_time_s": summary.get("wall_time_s"),
                "input": f"one matched-pair sentence ({self.meta['feature_spec']['tokens_per_pair']} tokens)"}


def lstm_macs_per_pair(net, meta: dict) -> int | None:
    """MACs of pairvo's network for one pair, by the baselines' counter where it exists; else None."""
    try:
        from .baselines import common
    except ImportError:
        return None
    budget = int(meta["feature_spec"]["tokens_per_pair"])
    try:
        if hasattr(common, "motion_net_macs_per_pair"):
            return int(common.motion_net_macs_per_pair(net, budget))
        if hasattr(common, "count_macs"):
            import torch

            tokens = torch.zeros(1, 1, budget, net.cfg.token_dim)
            mask = torch.ones(1, 1, budget, dtype=torch.bool)
            return int(common.count_macs(net, tokens, mask, torch.zeros(1, 1, net.cfg.pair_dim)))
    except Exception as exc:   # a counter that cannot read this network: the table shows "–"
        logger.warning("pairvo_lstm: MACs not counted: %s", exc)
    return None


def known_methods() -> tuple[str, ...]:
    """pairvo_lstm and every baseline :class:`pipelines.baselines.BaselineKind` names."""
    from .baselines import BaselineKind

    return ("pairvo_lstm", *[k.value for k in BaselineKind])


def __getattr__(name: str):
    # METHODS, the names a report config may list, follows the baselines package (imported lazily)
    if name == "METHODS":
        return known_methods()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: methods that read the feature dataset's matched pairs, so their per-frame cost includes the
#: feature stage (the DeepVO family reads raw frames); a baseline's ``cost()["uses_feature_stage"]``
#: overrides this
FEATURE_STAGE_METHODS = frozenset({"pairvo_lstm", "geometric", "ground_plane", "geometric_oracle", "flow_speed"})
#: one line per method, shown in the report's method table
DESCRIPTIONS = {
    "pairvo_lstm": "pairvo: the LSTM over FLANN_PSC-RANSAC matched-pair sentences, metric 6-DoF motion",
    "geometric": "E rotation and direction, step = training-set mean speed × dt, no learning",
    "ground_plane": "E rotation and direction, step from the road-plane cue × camera height, "
                    "5-pair running median, no learning",
    "geometric_oracle": "E rotation and direction, ground-truth step length (a reference, not a competitor)",
    "flow_speed": "seed 000: road-flow speed regression, E rotation and direction",
    "deepvo": "seed 002: DeepVO-style CNN-LSTM on raw frame pairs",
}


def _scenarios_of(train: str) -> list[str]:
    return list(SYNTHETIC_SCENARIOS) if train == "all" else [train]


def train_lstm_for(conf: dict, train: str, features: Path, runs: Path) -> Path:
    from .train_lstm import load_scenario_config, train_lstm

    sc = load_scenario_config(train)
    sc.update(features=str(features), runs=str(runs))
    sc["train"].update(conf.get("lstm") or {})
    return train_lstm(sc, progress=False)


def fit_baselines_for(conf: dict, train: str, features: Path, runs: Path) -> dict:
    """The configured baselines fitted on ``train``'s train/val splits (reused by fingerprint)."""
    from .baselines import fit_baselines, load_baseline, load_baselines_config

    settings = load_baselines_config(_resolve(REPO, conf["baselines"]) if conf.get("baselines") else None)
    wanted = {m: settings.get(m, {}) for m in conf["methods"] if m != "pairvo_lstm"}
    folders = fit_baselines(wanted, features, _scenarios_of(train), runs / "baselines" / train)
    return {name: load_baseline(folder) for name, folder in folders.items()}


# ---------------------------------------------------------------- data


def night_variants(real: dict) -> list[str]:
    """The derived-night variants ``real.derived_night`` asks for: true (default) → all of
    :data:`pipelines.report.derived.NIGHT_VARIANTS`, false → none, or a list of their names."""
    wanted = real.get("derived_night", True)
    if wanted is True or wanted is None:
        return list(NIGHT_VARIANTS)
    if wanted is False:
        return []
    if isinstance(wanted, str):
        wanted = [wanted]
    if not isinstance(wanted, (list, tuple)) or not all(isinstance(w, str) for w in wanted):
        raise ConfigError(f"real.derived_night must be true, false or a list of {sorted(NIGHT_VARIANTS)}, "
                          f"got {wanted!r}")
    unknown = sorted(set(wanted) - set(NIGHT_VARIANTS))
    if unknown:
        raise ConfigError(f"real.derived_night: unknown variant(s) {unknown}, "
                          f"expected some of {sorted(NIGHT_VARIANTS)}")
    return list(dict.fromkeys(wanted))


#: the normalisations the report compares on its real and derived sets unless the config says otherwise
COMPARE_NORMALISATIONS = ("none", "auto", "clahe", "blur_clahe")


def normalisation_methods(real: dict, preset: str) -> list[str]:
    """The normalisations ``real.compare_normalisations`` asks for (``features.detect.Normalise``
    values): true or absent → :data:`COMPARE_NORMALISATIONS`, false or [] → none (the comparison is
    off), or a list. The feature dataset's own setting ``preset`` is always among them (added last
    when the list lacks it)."""
    from features.detect import Normalise

    wanted = real.get("compare_normalisations", True)
    if wanted is True or wanted is None:
        wanted = list(COMPARE_NORMALISATIONS)
    if wanted is False:
        return []
    if isinstance(wanted, str):
        wanted = [wanted]
    valid = [m.value for m in Normalise]
    if not isinstance(wanted, (list, tuple)) or not all(isinstance(w, str) for w in wanted):
        raise ConfigError(f"real.compare_normalisations must be true, false or a list of {valid}, got {wanted!r}")
    unknown = sorted(set(wanted) - set(valid))
    if unknown:
        raise ConfigError(f"real.compare_normalisations: unknown method(s) {unknown}, expected some of {valid}")
    if not wanted:
        return []
    return list(dict.fromkeys([*wanted, preset]))


def illumination_comparison(conf: dict, manifest: dict, features: Path, data_dir: Path, real_sets: list[str],
                            kinds: dict[str, str]) -> dict | None:
    """:func:`pipelines.report.illumination.compare_normalisations` on each of ``real_sets`` (the KITTI-layout
    folders :func:`prepare_real_sets` wrote under ``data_dir``) under the feature dataset's config;
    None when there are none or the config turns it off."""
    from features.pair import FeatureConfig

    from pipelines.report.illumination import compare_normalisations
    from .readers import open_sequence

    fconf = FeatureConfig.from_dict(manifest["config"], features / "_manifest.json")
    preset = fconf.detect.normalise.value
    methods = normalisation_methods(conf.get("real") or {}, preset)
    if not methods or not real_sets:
        return None
    t0 = time.perf_counter()
    sets = {}
    for name in real_sets:
        try:
            reader = open_sequence(f"kitti:{data_dir / name}")
            sets[name] = {"data": kinds.get(name, REAL_SETS.get(name, "real")),
                          **compare_normalisations(reader, fconf, methods)}
        except InputError as exc:
            logger.warning("%s: normalisations not compared: %s", name, exc)
    seconds = time.perf_counter() - t0
    logger.info("illumination normalisations %s compared on %d sets in %.1f s", methods, len(sets), seconds)
    return {"methods": methods, "preset": preset, "feature_preset": fconf.name, "seconds": seconds, "sets": sets}


def prepare_real_sets(conf: dict, features: Path, data_dir: Path) -> list[str]:
    """Write the resized real clip and its derived-night copies, extract them into ``features``."""
    from features.dataset import read_manifest
    from features.pair import FeatureConfig

    from pipelines.report.derived import write_kitti_variant
    from .extract_features import Source, extract_features

    real = conf.get("real") or {}
    if not real.get("clip"):
        return []
    clip = _resolve(Path(conf["_dir"]), real["clip"])
    if not clip.is_dir():
        raise InputError(clip, "the real KITTI clip is missing (expected ../shared/data/kitti/06-clip)")
    scale = float(real.get("scale", 0.5))
    sources = [Source(f"kitti:{write_kitti_variant(clip, data_dir / 'kitti_real', scale)}", "kitti_real", "test")]
    for variant in night_variants(real):
        name = f"kitti_{variant}"
        night = write_kitti_variant(clip, data_dir / name, scale, night=NIGHT_VARIANTS[variant])
        sources.append(Source(f"kitti:{night}", name, "test"))
    manifest = read_manifest(features)
    fconf = FeatureConfig.from_dict(manifest["config"], features / "_manifest.json")
    # the real sets are the report's own: extracted under the dataset's latest config, redone
    # when an earlier config wrote them (a preset upgrade), reused otherwise
    ours = {s.scenario for s in sources}
    stale = any(e.get("fingerprint") != manifest.get("fingerprint")
                for e in manifest.get("sequences", []) if e.get("scenario") in ours)
    extract_features(fconf, sources, features, chunk_frames=int(manifest.get("chunk_frames", 200)),
                     overwrite=stale, progress=False)
    return [s.scenario for s in sources]


# ---------------------------------------------------------------- scoring


def score(gt: np.ndarray, est: np.ndarray, stamps: np.ndarray,
          turn_threshold_deg_s: float = TURN_THRESHOLD_DEG_S) -> dict:
    """The report's numbers for one sequence: metric (SE(3)) and Sim(3) ATE, drift, speed, KITTI,
    the paper's per-pair RMSE of translation [%] and rotation [°] (``t_rmse_pct``, ``r_rmse_deg``;
    :func:`core.metrics.paper_errors`, metric, unaligned) and the same on the straight and
    the turning pairs (``motion_subsets``).

    ``drift_pct`` is anchored and unaligned (:func:`core.metrics.final_drift_pct`); the
    SE(3)-aligned final error is kept beside it as ``drift_se3_pct``."""
    m = evaluate_poses(gt, est, Alignment.SE3, stamps, turn_threshold_deg_s=turn_threshold_deg_s)
    sim, _ = align(gt, est, Alignment.SIM3)
    return {"ate_se3_m": m.ate.rmse, "ate_sim3_m": float(np.sqrt(np.mean(ate_errors(gt, sim) ** 2))),
            "drift_pct": m.drift_pct, "drift_se3_pct": m.drift_aligned_pct, "speed_rmse_mps": m.speed_rmse_mps,
            "speed_mse": None if m.speed_rmse_mps is None else m.speed_rmse_mps ** 2,
            "t_err_pct": None if m.kitti is None else m.kitti.t_err_pct,
            "r_err_deg_per_100m": None if m.kitti is None else m.kitti.r_err_deg_per_100m,
            "path_length_m": m.path_length_m,
            "t_rmse_pct": m.paper.t_rmse_pct, "r_rmse_deg": m.paper.r_rmse_deg,
            "n_pairs": m.paper.n_pairs, "n_pairs_t": m.paper.n_pairs_t,
            "motion_subsets": {k: _paper_dict(v) for k, v in (m.motion_subsets or {}).items()}}


def _paper_dict(p: PaperErrors) -> dict:
    return {"t_rmse_pct": p.t_rmse_pct, "r_rmse_deg": p.r_rmse_deg, "n_pairs": p.n_pairs, "n_pairs_t": p.n_pairs_t}


def pool_paper(parts: list[dict]) -> dict:
    """The paper's RMSE figures over the pairs of several sequences (or subsets) pooled: each part's
    mean square weighted by its pairs (``n_pairs_t`` for translation, ``n_pairs`` for rotation)."""
    def pooled(key, count):
        num = sum(p[count] * p[key] ** 2 for p in parts if p.get(key) is not None and p.get(count))
        den = sum(p[count] for p in parts if p.get(key) is not None and p.get(count))
        return float(np.sqrt(num / den)) if den else None

    return {"t_rmse_pct": pooled("t_rmse_pct", "n_pairs_t"), "r_rmse_deg": pooled("r_rmse_deg", "n_pairs"),
            "n_pairs": int(sum(p.get("n_pairs") or 0 for p in parts)),
            "n_pairs_t": int(sum(p.get("n_pairs_t") or 0 for p in parts))}


def _mean(rows: list[dict], key: str) -> float | None:
    vals = [r[key] for r in rows if r.get(key) is not None and np.isfinite(r[key])]
    return float(np.mean(vals)) if vals else None


@dataclass
class Cell:
    method: str
    train: str
    test: str
    data: str
    sequences: list[dict]

    def to_dict(self) -> dict:
        paper = pool_paper(self.sequences)
        subsets = {k: pool_paper([s["motion_subsets"][k] for s in self.sequences if k in s.get("motion_subsets", {})])
                   for k in MOTION_TYPES}
        return {"method": self.method, "train": self.train, "test": self.test, "data": self.data,
                **{k: _mean(self.sequences, k) for k in HEADLINE + ("speed_mse",)},
                # the paper's figures: RMSE over all the test set's pairs (not a mean of sequences)
                "t_rmse_pct": paper["t_rmse_pct"], "r_rmse_deg": paper["r_rmse_deg"],
                "motion_subsets": subsets, "sequences": self.sequences}


def generalization(cells: list[Cell], method: str, key: str = "ate_se3_m") -> float | None:
    """Mean cross-scenario error over mean in-scenario error, on the synthetic scenarios."""
    diag = [c.to_dict()[key] for c in cells if c.method == method and c.train == c.test]
    off = [c.to_dict()[key] for c in cells
           if c.method == method and c.train in SYNTHETIC_SCENARIOS and c.test in SYNTHETIC_SCENARIOS
           and c.train != c.test]
    diag, off = [v for v in diag if v is not None], [v for v in off if v is not None]
    if not diag or not off or np.mean(diag) == 0:
        return None
    return float(np.mean(off) / np.mean(diag))


# ---------------------------------------------------------------- the report


def scenario_report(conf: dict, out: str | os.PathLike) -> Path:
    """Train what is missing, evaluate every method everywhere, write the report; → report.html."""
    from features.dataset import read_manifest

    from .baselines import load_baseline_sequences

    base = Path(conf["_dir"])
    features, runs, out = _resolve(base, conf["features"]), _resolve(base, conf["runs"]), Path(out)
    if read_manifest(features) is None:
        raise InputError(features, "no feature dataset here (no _manifest.json); run extract-features first")
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    t_start = time.perf_counter()

    real_sets = prepare_real_sets(conf, features, out / "data")
    manifest = read_manifest(features)
    from .train_lstm import load_scenario_config

    budget = int(load_scenario_config(conf["train_scenarios"][0])["tokens_per_pair"])
    from models.data import DEFAULT_CAMERA_HEIGHT

    def scenario_height(sc: str) -> float:
        try:
            return float(load_scenario_config(sc).get("camera_height_m", DEFAULT_CAMERA_HEIGHT))
        except (ConfigError, InputError):
            return DEFAULT_CAMERA_HEIGHT

    # camera heights for pairs without their own camera_height column (ground_plane's scale):
    # a scenario config's for the rendered sets, the real clip's configured one for the real sets
    test_sets = {sc: load_baseline_sequences(features, [sc], "test", budget, camera_height_m=scenario_height(sc))
                 for sc in test_scenarios_of(conf, manifest)}
    real_height = float((conf.get("real") or {}).get("camera_height_m", DEFAULT_CAMERA_HEIGHT))
    for name in real_sets:
        test_sets[name] = load_baseline_sequences(features, [name], "test", budget, camera_height_m=real_height)
    kinds = {name: REAL_SETS.get(name, "synthetic") for name in test_sets}
    model_from_real = (conf.get("real") or {}).get("model_from", "all")
    if model_from_real not in conf["train_scenarios"]:  # e.g. a report trained on one scenario only
        model_from_real = conf["train_scenarios"][-1]

    turn_threshold = turn_threshold_of(conf)
    cells: list[Cell] = []
    predictions: dict[tuple[str, str, str], np.ndarray] = {}
    costs: dict[str, dict[str, dict]] = {}
    descriptions: dict[str, str] = {}
    for train in conf["train_scenarios"]:
        methods = fit_baselines_for(conf, train, features, runs)
        if "pairvo_lstm" in conf["methods"]:
            methods["pairvo_lstm"] = LstmMethod(train_lstm_for(conf, train, features, runs))
        for method_name in conf["methods"]:
            method = methods[method_name]
            costs.setdefault(method_name, {})[train] = method_cost(method_name, method)
            if not DESCRIPTIONS.get(method_name) and getattr(method, "description", None):
                descriptions[method_name] = str(method.description)
            for test, seqs in test_sets.items():
                rows = []
                for seq in seqs:
                    t0 = time.perf_counter()
                    motion = method.predict(seq)
                    seconds = time.perf_counter() - t0
                    gt = compose_relative(seq.tensors.target.astype(np.float64))
                    est = compose_relative(np.asarray(motion, dtype=np.float64))
                    predictions[(method_name, train, seq.tensors.name)] = est
                    rows.append({"sequence": seq.tensors.name, "pairs": len(seq.tensors),
                                 "ms_per_frame": 1e3 * seconds / max(len(seq.tensors), 1),
                                 **score(gt, est, seq.tensors.timestamps, turn_threshold)})
                cells.append(Cell(method_name, train, test, kinds[test], rows))
            logger.info("%s trained on %s: evaluated on %d test sets", method_name, train, len(test_sets))

    figures = _figures(conf, test_sets, predictions, cells, out / "figures", model_from_real)
    comparison = illumination_comparison(conf, manifest, features, out / "data", real_sets, kinds)
    feature_timing = feature_stage_timing(manifest, features, out / "data", real_sets, comparison)
    results = _results(conf, cells, test_sets, kinds, manifest, time.perf_counter() - t_start, model_from_real)
    for m, d in descriptions.items():
        results["methods"][m]["description"] = d
    results.update(paper_sections(results, conf, model_from_real, costs, feature_timing))
    results["illumination"] = illumination(features, test_sets, kinds)
    if comparison is not None:
        results["illumination_comparison"] = comparison
    (out / "results.json").write_text(json.dumps(results, indent=2, default=float) + "\n")
    (out / "report.md").write_text(_markdown(results))
    path = out / "report.html"
    tmp = out / ".report.html.tmp"
    tmp.write_text(_html(results, figures))
    os.replace(tmp, path)
    return path


def _figures(conf, test_sets, predictions, cells, fig_dir: Path, model_from_real: str) -> dict[str, list[Path]]:
    from pipelines.common.plots import plot_heatmap, plot_methods_top_down

    figs: dict[str, list[Path]] = {"trajectories": [], "matrices": []}
    for test, seqs in test_sets.items():
        train = test if test in conf["train_scenarios"] else model_from_real
        for seq in seqs:
            gt = compose_relative(seq.tensors.target.astype(np.float64))
            ests = {m: predictions[(m, train, seq.tensors.name)] for m in conf["methods"]
                    if (m, train, seq.tensors.name) in predictions}
            stem = seq.tensors.name.replace("/", "__")
            figs["trajectories"].append(plot_methods_top_down(
                gt, ests, Alignment.SE3, fig_dir / f"traj-{stem}.png",
                title=f"{seq.tensors.name} ({REAL_SETS.get(test, 'synthetic')}), models trained on {train}"))
    cols = list(test_sets)
    for method in conf["methods"]:
        mat = np.full((len(conf["train_scenarios"]), len(cols)), np.nan)
        for c in cells:
            if c.method == method:
                v = c.to_dict()["ate_se3_m"]
                mat[conf["train_scenarios"].index(c.train), cols.index(c.test)] = np.nan if v is None else v
        figs["matrices"].append(plot_heatmap(mat, [f"train {t}" for t in conf["train_scenarios"]],
                                             [f"{c} ({REAL_SETS.get(c, 'synthetic')})" for c in cols],
                                             fig_dir / f"matrix-{method}.png",
                                             title=f"{method}: metric ATE (SE(3)) [m]", label="ATE [m]"))
    return figs


def _results(conf, cells, test_sets, kinds, manifest, wall, model_from_real) -> dict:
    methods = conf["methods"]
    gen = {m: generalization(cells, m) for m in methods}
    cell_dicts = [c.to_dict() for c in cells]

    def cell(m, tr, te):
        return next((c for c in cell_dicts if c["method"] == m and c["train"] == tr and c["test"] == te), None)

    goals = []
    competitors = [m for m in methods if m != "pairvo_lstm" and not (m == "geometric_oracle")]
    if "pairvo_lstm" in methods:
        for sc in conf["test_scenarios"]:
            if sc not in conf["train_scenarios"]:
                continue
            mine = cell("pairvo_lstm", sc, sc)["ate_se3_m"]
            others = {m: cell(m, sc, sc)["ate_se3_m"] for m in competitors}
            ok = all(v is None or mine < v for v in others.values())
            goals.append({"goal": f"LSTM beats every non-oracle baseline in metric ATE on {sc} (synthetic)",
                          "met": bool(ok), "lstm": mine, "baselines": others})
        real = cell("pairvo_lstm", model_from_real, "kitti_real")
        if real is not None:
            goals.append({"goal": f"real KITTI 06 clip: drift (anchored at the first GT pose, no alignment) "
                                  f"<= 3 % of distance (model trained on rendered "
                                  f"{model_from_real} data only)",
                          "met": bool(real["drift_pct"] is not None and real["drift_pct"] <= 3.0),
                          "value": real["drift_pct"]})
            goals.append({"goal": "real KITTI 06 clip: speed RMSE <= 1 m/s",
                          "met": bool(real["speed_rmse_mps"] is not None and real["speed_rmse_mps"] <= 1.0),
                          "value": real["speed_rmse_mps"]})
        if gen.get("pairvo_lstm") is not None and gen.get("deepvo") is not None:
            goals.append({"goal": "LSTM generalization figure lower than the CNN-LSTM's (DeepVO)",
                          "met": bool(gen["pairvo_lstm"] < gen["deepvo"]),
                          "lstm": gen["pairvo_lstm"], "deepvo": gen["deepvo"]})
    return {
        "generated": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "wall_time_s": wall,
        "features_fingerprint": manifest.get("fingerprint"),
        "feature_preset": (manifest.get("config") or {}).get("name"),
        "real_camera_height_m": float((conf.get("real") or {}).get("camera_height_m", 1.65)),
        "test_sets": {name: {"data": kinds[name], "sequences": [s.tensors.name for s in seqs],
                             "pairs": int(sum(len(s.tensors) for s in seqs))} for name, seqs in test_sets.items()},
        "methods": {m: {"oracle": m == "geometric_oracle", "description": DESCRIPTIONS.get(m, "")} for m in methods},
        "generalization_ate": gen,
        "goals": goals,
        "cells": cell_dicts,
        "notes": [
            "ms_per_frame is each method's own prediction time per frame pair, measured in this run; the "
            "feature extraction that pairvo_lstm, geometric_* and flow_speed's rotation share is not included.",
            "geometric_oracle takes its step length from the ground truth: a reference, not a competitor.",
            "Every model works in camera heights; metres come from the camera height: the rendered sequence's "
            f"true height (its camera_height column), {float((conf.get('real') or {}).get('camera_height_m', 1.65))} m "
            "(real.camera_height_m) for the real clips. ground_plane's step is the smoothed road-plane cue "
            "(features.road_plane) × that height.",
            "Metric ATE uses SE(3) alignment only (the method must find scale itself); Sim(3) ATE is given beside it.",
            "Drift is the final position error, in % of the ground-truth path length, of the estimate anchored at "
            "the first ground-truth pose (gt_0 · est_0⁻¹ · est_i) with no alignment; results.json also keeps the "
            "SE(3)-aligned final error as drift_se3_pct.",
            "kitti_real: real KITTI 06 frames 0-50, resized to the renderer's resolution. Derived from the same "
            "real frames (real geometry and motion, simulated night photometry): kitti_derived_night_dim, darkened "
            "uniformly, gain-noised and blurred; kitti_derived_night_lit, the day image relit before the same "
            "sensor chain by a headlight cone on the road ahead, pools under street lamps placed in the world "
            "along the ground-truth path, and the lamp heads saturated with bloom (a road-plane photometric "
            "approximation, pipelines.report.derived). All other test sets are rendered (synthetic).",
            "Illumination: the share of each test set's frames by the normalisation they got before detection "
            "(the pairs table's norm0/norm1; n/a where the dataset predates them), and the median matches and "
            "PSC inliers per pair.",
        ],
    }


# ---------------------------------------------------------------- the paper's tables


def test_scenarios_of(conf: dict, manifest: dict) -> list[str]:
    """``test_scenarios``, then each ``paired_routes`` night set not among them whose test split the
    feature dataset holds (a paired night is a test set of its own, scored by every model)."""
    held = {e.get("scenario") for e in (manifest or {}).get("sequences", []) if e.get("split") == "test"}
    extra = [n for n in (conf.get("paired_routes") or {}) if n in held]
    return list(dict.fromkeys([*conf["test_scenarios"], *extra]))


def turn_threshold_of(conf: dict) -> float:
    """``turn_threshold_deg_s`` of the report config (°/s; :data:`core.metrics.TURN_THRESHOLD_DEG_S`)."""
    v = conf.get("turn_threshold_deg_s", TURN_THRESHOLD_DEG_S)
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ConfigError(f"turn_threshold_deg_s must be a number of °/s, got {v!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise ConfigError(f"turn_threshold_deg_s must be > 0 °/s, got {v}")
    return v


def method_cost(name: str, method) -> dict:
    """A method's ``cost()`` (parameters, MACs per pair, training wall time, …) where it has one;
    the keys it lacks are None. Never fails the report: a cost that cannot be had is "–"."""
    out = {"parameters": None, "macs_per_pair": None, "passes_per_pair": None, "train_wall_time_s": None,
           "input": None, "uses_feature_stage": name in FEATURE_STAGE_METHODS}
    fn = getattr(method, "cost", None)
    if callable(fn):
        try:
            got = dict(fn() or {})
        except Exception as exc:
            logger.warning("%s: cost() failed: %s", name, exc)
            got = {}
        for alias in ("train_seconds", "training_seconds", "train_s"):
            if got.get("train_wall_time_s") is None and got.get(alias) is not None:
                got["train_wall_time_s"] = got[alias]
        out.update({k: got[k] for k in out if k in got})
    return out


def feature_stage_timing(manifest: dict, features: Path, data_dir: Path, real_sets: list[str],
                         comparison: dict | None = None) -> dict | None:
    """The streaming feature stage's time per frame (what ``vo-infer`` runs before the model:
    :class:`features.pair.PairStream` under the feature dataset's config, detection, description,
    matching, PSC-RANSAC, road plane), measured once here on the real clip ``kitti_real`` (without it,
    on the first test sequence the dataset holds). Frames are decoded before the clock starts. None when no
    sequence can be read. When the illumination ``comparison`` already streamed the real clip under
    the dataset's own setting, its time is used instead of streaming the clip again."""
    from features.pair import FeatureConfig

    from pipelines.report.illumination import stream_results
    from .readers import open_sequence

    done = ((comparison or {}).get("sets") or {}).get("kitti_real")
    preset = (comparison or {}).get("preset")
    if done and preset in done.get("stream_seconds", {}):
        seconds = done["stream_seconds"][preset]
        return {"set": "kitti_real", "frames": done["frames"], "seconds": seconds,
                "ms_per_frame": 1e3 * seconds / max(done["frames"], 1), "feature_preset": comparison["feature_preset"]}
    if "kitti_real" in real_sets:
        name, source = "kitti_real", f"kitti:{data_dir / 'kitti_real'}"
    else:
        test = sorted((e for e in manifest.get("sequences", []) if e.get("split") == "test" and e.get("source")),
                      key=lambda e: e.get("scenario") != "kitti_real")   # the real clip if the dataset has it
        if not test:
            return None
        name, source = f"{test[0]['scenario']}/{test[0]['sequence']}", test[0]["source"]
    try:
        fconf = FeatureConfig.from_dict(manifest["config"], features / "_manifest.json")
        reader = open_sequence(source)
        images, errors = [], []
        for i in range(len(reader)):
            img, why, _ = reader.try_read_image(i)
            images.append(img)
            errors.append(why)
        t0 = time.perf_counter()
        stream_results(images, errors, np.asarray(reader.timestamps, np.float64), reader.intrinsics.K, fconf)
        seconds = time.perf_counter() - t0
    except (InputError, ConfigError, OSError, KeyError) as exc:
        logger.warning("feature stage not timed on %s: %s", name, exc)
        return None
    return {"set": name, "frames": len(images), "seconds": seconds,
            "ms_per_frame": 1e3 * seconds / max(len(images), 1), "feature_preset": fconf.name}


#: the figures the day → night table compares
DAY_NIGHT_KEYS = (("t_rmse_pct", "translation RMSE [%]"), ("r_rmse_deg", "rotation RMSE [°]"),
                  ("ate_se3_m", "metric ATE, SE(3) [m]"), ("drift_pct", "drift [%]"))


def paired_routes(conf: dict, test_sets) -> dict[str, str]:
    """``paired_routes`` {night test set: day test set} where both test sets exist."""
    return {n: d for n, d in (conf.get("paired_routes") or {}).items() if n in test_sets and d in test_sets}


def model_for(test: str, conf: dict, model_from_real: str) -> str:
    """The train scenario whose models score ``test`` in the paper's tables: its own (in-scenario),
    else the day route's of a paired night set, else ``real.model_from``."""
    trains = conf["train_scenarios"]
    if test in trains:
        return test
    day = (conf.get("paired_routes") or {}).get(test)
    if day in trains:
        return day
    return model_from_real


def paper_sections(results: dict, conf: dict, model_from_real: str, costs: dict | None = None,
                   feature_timing: dict | None = None) -> dict:
    """results.json's ``paper_by_sequence`` (the seed's Tables 1–3), ``motion_subsets``, ``day_night``
    and ``cost``, from ``results["cells"]``."""
    methods = list(conf["methods"])
    cells = {(c["method"], c["train"], c["test"]): c for c in results["cells"]}
    threshold = turn_threshold_of(conf)
    rows, subsets = [], {}
    for test, info in results["test_sets"].items():
        train = model_for(test, conf, model_from_real)
        per_seq = {m: {s["sequence"]: s for s in cells[(m, train, test)]["sequences"]}
                   for m in methods if (m, train, test) in cells}
        for seq in info["sequences"]:
            any_row = next((v[seq] for v in per_seq.values() if seq in v), {})
            rows.append({"test": test, "data": info["data"], "sequence": seq, "train": train,
                         "pairs": any_row.get("pairs"),
                         "methods": {m: {k: v[seq].get(k) for k in ("t_rmse_pct", "r_rmse_deg")}
                                     for m, v in per_seq.items() if seq in v}})
        first = next((cells[(m, train, test)] for m in methods if (m, train, test) in cells), None)
        subsets[test] = {
            "data": info["data"], "train": train,
            "pairs": {k: (first["motion_subsets"][k]["n_pairs"] if first else 0) for k in MOTION_TYPES},
            "methods": {m: {k: cells[(m, train, test)]["motion_subsets"][k] for k in MOTION_TYPES}
                        for m in methods if (m, train, test) in cells}}
    day_night = {}
    for night, day in paired_routes(conf, results["test_sets"]).items():
        if day not in conf["train_scenarios"]:
            logger.warning("paired_routes %s → %s: no model trained on %s, the day → night table is omitted",
                           night, day, day)
            continue
        own = night if night in conf["train_scenarios"] else ("night" if "night" in conf["train_scenarios"]
                                                               else None)
        entry = {"day": day, "night": night, "model_from": day, "night_model_from": own, "methods": {}}
        for m in methods:
            d, n = cells.get((m, day, day)), cells.get((m, day, night))
            if d is None or n is None:
                continue
            o = cells.get((m, own, night)) if own else None
            fig = {"day": {k: d.get(k) for k, _ in DAY_NIGHT_KEYS}, "night": {k: n.get(k) for k, _ in DAY_NIGHT_KEYS}}
            fig["night_minus_day"] = {k: None if fig["day"][k] is None or fig["night"][k] is None
                                      else fig["night"][k] - fig["day"][k] for k, _ in DAY_NIGHT_KEYS}
            fig["night_over_day"] = {k: None if not fig["day"][k] or fig["night"][k] is None
                                     else fig["night"][k] / fig["day"][k] for k, _ in DAY_NIGHT_KEYS}
            fig["night_own_model"] = None if o is None else {k: o.get(k) for k, _ in DAY_NIGHT_KEYS}
            entry["methods"][m] = fig
        day_night[night] = entry
    cost_train = model_from_real
    cost = {"model_from": cost_train, "feature_stage": feature_timing, "methods": {}}
    feature_ms = None if not feature_timing else feature_timing.get("ms_per_frame")
    for m in methods:
        by_train = (costs or {}).get(m, {})
        c = {"parameters": None, "macs_per_pair": None, "passes_per_pair": None, "train_wall_time_s": None,
             "input": None, **(by_train.get(cost_train) or next(iter(by_train.values()), None) or {})}
        ms = [x["ms_per_frame"] for x in results["cells"] if x["method"] == m and x.get("ms_per_frame") is not None]
        c["ms_per_frame"] = float(np.mean(ms)) if ms else None
        uses = c.get("uses_feature_stage", m in FEATURE_STAGE_METHODS)
        c["uses_feature_stage"] = bool(uses)
        c["feature_ms_per_frame"] = feature_ms if uses else None
        c["total_ms_per_frame"] = (None if c["ms_per_frame"] is None or (uses and feature_ms is None)
                                   else c["ms_per_frame"] + (feature_ms if uses else 0.0))
        macs, passes = c.get("macs_per_pair"), c.get("passes_per_pair")
        c["macs_per_pair_spent"] = None if macs is None else float(macs) * float(passes or 1.0)
        c["by_train"] = {t: v.get("train_wall_time_s") for t, v in by_train.items()}
        cost["methods"][m] = c
    return {"paper_by_sequence": {"model": "in-scenario (the test set's own scenario; a paired night set without "
                                           "its own model: its day route's; real and derived sets: "
                                           f"real.model_from = {model_from_real})", "rows": rows},
            "motion_subsets": {"turn_threshold_deg_s": threshold, "min_step_m": MIN_STEP_M, "sets": subsets},
            "day_night": day_night, "cost": cost}


PAPER_TITLE = "The paper's figures per sequence: RMSE of translation [%] and rotation [°] (in-scenario models)"
SUBSETS_TITLE = "Straight and turning pairs: RMSE of translation [%] and rotation [°]"
DAY_NIGHT_TITLE = "Day → night on the same route"
COST_TITLE = "Cost per method"


def _paper_rows(results: dict) -> tuple[list[str], list[list[str]]]:
    """Tables 1–3 of the seed: one row per test set × sequence, translation % and rotation ° per method."""
    methods = list(results["methods"])
    header = ["test set", "sequence", "models from"] + [f"{m} {u}" for m in methods for u in ("t [%]", "r [°]")]
    rows = []
    for r in (results.get("paper_by_sequence") or {}).get("rows", []):
        vals = []
        for m in methods:
            v = r["methods"].get(m) or {}
            vals += [_fmt(v.get("t_rmse_pct"), 2), _fmt(v.get("r_rmse_deg"), 3)]
        rows.append([f"{r['test']} ({r['data']})", r["sequence"], r["train"]] + vals)
    return header, rows


def _subset_rows(results: dict) -> tuple[list[str], list[list[str]]]:
    """One row per test set × motion type, translation % and rotation ° per method."""
    methods = list(results["methods"])
    header = ["test set", "pairs", "models from"] + [f"{m} {u}" for m in methods for u in ("t [%]", "r [°]")]
    rows = []
    for test, v in ((results.get("motion_subsets") or {}).get("sets") or {}).items():
        for kind in MOTION_TYPES:
            vals = []
            for m in methods:
                f = (v["methods"].get(m) or {}).get(kind) or {}
                vals += [_fmt(f.get("t_rmse_pct"), 2), _fmt(f.get("r_rmse_deg"), 3)]
            rows.append([f"{test} ({v['data']})", f"{kind}: {v['pairs'].get(kind, 0)}", v["train"]] + vals)
    return header, rows


def _subsets_caption(results: dict) -> str:
    ms = results.get("motion_subsets") or {}
    return (f"A pair turns when the ground truth's yaw change over the pair, divided by its dt, exceeds "
            f"{ms.get('turn_threshold_deg_s', TURN_THRESHOLD_DEG_S):g} °/s (turn_threshold_deg_s); the others are "
            "straight. RMSE over the subset's pairs of all the test set's sequences; translation skips pairs "
            f"shorter than {ms.get('min_step_m', MIN_STEP_M):g} m. \"–\": no such pair.")


def _day_night_rows(entry: dict) -> tuple[list[str], list[list[str]]]:
    header = ["method", "figure", f"day ({entry['day']})", f"night ({entry['night']})", "night − day", "night / day",
              f"night, {entry['night_model_from']} model" if entry.get("night_model_from") else "night, night model"]
    rows = []
    for m, fig in entry["methods"].items():
        for k, label in DAY_NIGHT_KEYS:
            own = fig.get("night_own_model") or {}
            rows.append([m, label, _fmt(fig["day"][k]), _fmt(fig["night"][k]), _fmt(fig["night_minus_day"][k]),
                         _fmt(fig["night_over_day"][k], 2), _fmt(own.get(k))])
    return header, rows


def _day_night_caption(entry: dict) -> str:
    own = entry.get("night_model_from")
    return (f"{entry['night']} renders the route of {entry['day']} at night. Day and night columns use the models "
            f"trained on {entry['model_from']} (day) on both; degradation is night − day and night / day. "
            + (f"The last column scores the night set with the models trained on {own}." if own
               else "No night model was trained, so the last column is empty."))


def _int(v) -> str:
    return "–" if v is None else f"{int(round(float(v))):,}"


def _cost_rows(results: dict) -> tuple[list[str], list[list[str]]]:
    cost = results.get("cost") or {}
    header = ["method", "input", "parameters (trainable)", "MACs / pair (network)", "training wall time [s]",
              "prediction [ms / frame]", "feature stage [ms / frame]", "total [ms / frame]"]
    rows = []
    for m, c in (cost.get("methods") or {}).items():
        rows.append([m, c.get("input") or ("matched pairs (feature dataset)" if c.get("uses_feature_stage") else "–"),
                     _int(c.get("parameters")), _int(c.get("macs_per_pair_spent")),
                     _fmt(c.get("train_wall_time_s"), 1), _fmt(c.get("ms_per_frame"), 2),
                     _fmt(c.get("feature_ms_per_frame"), 1), _fmt(c.get("total_ms_per_frame"), 1)])
    return header, rows


def _cost_caption(results: dict) -> str:
    cost = results.get("cost") or {}
    fs = cost.get("feature_stage") or {}
    timing = (f"the streaming feature stage (features.pair.PairStream, preset {fs.get('feature_preset')}) timed once "
              f"on {fs.get('set')} ({fs.get('frames')} frames, decoding excluded), {fs.get('ms_per_frame', 0.0):.1f} ms "
              "per frame, counted for every method that reads matched pairs" if fs else
              "the feature stage was not timed in this run")
    return ("Parameters: trainable weights as each method's cost() counts them (a rule's fitted constants, such as "
            "geometric's mean speed, count; pairvo_lstm's from its run's summary.json). MACs: "
            "multiply-accumulates of the network for one pair, counted from the layer shapes (convolutions, linear "
            "layers, recurrent gates; not the feature stage, RANSAC or image decoding), times the passes a method "
            "spends per pair (cnn_bilstm_vo's overlapping windows). Training wall time: fitting the "
            f"{cost.get('model_from')} model on this machine (recorded when it was trained; reused models keep "
            "theirs). Prediction: each method's own time per frame pair in this run, averaged over every test set; "
            f"feature stage: {timing}; total: the two added. \"–\": not applicable or not recorded.")


def _md_table(title: str, header: list[str], rows: list[list[str]], caption: str | None = None) -> list[str]:
    lines = ["", f"## {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines + (["", caption] if caption else [])


def _paper_tables(results: dict) -> list[tuple[str, list[str], list[list[str]], str | None]]:
    """The paper-shaped tables present in ``results``: (title, header, rows, caption)."""
    out = []
    if results.get("paper_by_sequence"):
        out.append((PAPER_TITLE, *_paper_rows(results),
                    "The paper's figures per pair T_i⁻¹T_{i+1}, metric (no alignment, scale as estimated): "
                    "translation 100 · ‖t_est − t_gt‖ / ‖t_gt‖ (pairs of at least "
                    f"{(results.get('motion_subsets') or {}).get('min_step_m', MIN_STEP_M):g} m), rotation "
                    "angle(R_estᵀ R_gt), each an RMSE over the sequence's pairs. Models: "
                    + results["paper_by_sequence"]["model"] + "."))
    if results.get("motion_subsets"):
        out.append((SUBSETS_TITLE, *_subset_rows(results), _subsets_caption(results)))
    for night, entry in (results.get("day_night") or {}).items():
        out.append((f"{DAY_NIGHT_TITLE}: {entry['day']} → {night}", *_day_night_rows(entry), _day_night_caption(entry)))
    if results.get("cost"):
        out.append((COST_TITLE, *_cost_rows(results), _cost_caption(results)))
    return out


NA = "n/a"


def illumination(features: Path, test_sets: dict, kinds: dict[str, str]) -> dict[str, dict]:
    """Per test set: the share of its frames by the illumination normalisation they got before
    detection (the pairs table's ``norm0`` / ``norm1``: each pair's first frame, plus the last
    pair's second), and the median ``n_matches`` and ``n_psc_inliers`` per pair.

    A dataset written before the normalisation columns existed (or a pair without a value)
    counts as ``"n/a"``."""
    import pyarrow.compute as pc

    from features.dataset import open_table

    table = open_table(features, "pairs")
    has_norm = {"norm0", "norm1"} <= set(table.schema.names)
    columns = ["pair", "n_matches", "n_psc_inliers"] + (["norm0", "norm1"] if has_norm else [])
    out = {}
    for name, seqs in test_sets.items():
        norms: list[str] = []
        matches: list[np.ndarray] = []
        inliers: list[np.ndarray] = []
        for seq in seqs:
            scenario, _, sequence = seq.tensors.name.partition("/")
            flt = (pc.field("scenario") == scenario) & (pc.field("sequence") == sequence)
            # part files older than the schema's norm columns read as nulls under its explicit schema
            t = table.to_table(columns=columns, filter=flt).sort_by("pair")
            if t.num_rows == 0:
                continue
            matches.append(t["n_matches"].to_numpy(zero_copy_only=False).astype(np.float64))
            inliers.append(t["n_psc_inliers"].to_numpy(zero_copy_only=False).astype(np.float64))
            if has_norm:
                frame_norms = t["norm0"].to_pylist() + t["norm1"].to_pylist()[-1:]
            else:
                frame_norms = [None] * (t.num_rows + 1)
            norms += [n if n else NA for n in frame_norms]
        counts: dict[str, int] = {}
        for n in norms:
            counts[n] = counts.get(n, 0) + 1
        m = np.concatenate(matches) if matches else np.zeros(0)
        i = np.concatenate(inliers) if inliers else np.zeros(0)
        out[name] = {"data": kinds.get(name, "synthetic"), "frames": len(norms), "pairs": int(len(m)),
                     "normalisation": {k: counts[k] / len(norms) for k in sorted(counts)} if norms else {},
                     "median_n_matches": float(np.nanmedian(m)) if len(m) else None,
                     "median_n_psc_inliers": float(np.nanmedian(i)) if len(i) else None}
    return out


def _illumination_rows(results: dict) -> tuple[list[str], list[list[str]]]:
    """The Illumination table: test set, frames, one share column per normalisation, medians."""
    ill = results.get("illumination") or {}
    seen = {k for v in ill.values() for k in v["normalisation"]}
    methods = sorted(seen - {NA, "none"}, key=str)
    methods = (["none"] if "none" in seen else []) + methods + ([NA] if NA in seen else [])
    header = ["test set", "frames"] + [f"norm {m} [%]" for m in methods] + ["median matches / pair",
                                                                            "median PSC inliers / pair"]
    rows = []
    for name, v in ill.items():
        rows.append([f"{name} ({v['data']})", str(v["frames"])]
                    + [_fmt(100.0 * v["normalisation"].get(m, 0.0), 0) for m in methods]
                    + [_fmt(v["median_n_matches"], 1), _fmt(v["median_n_psc_inliers"], 1)])
    return header, rows


ILLUMINATION_TITLE = "Illumination: frames by normalisation, matches and PSC inliers per pair"
COMPARISON_TITLE = "Illumination normalisation compared (real and derived sets)"


def _comparison_rows(results: dict) -> tuple[list[str], list[list[str]]]:
    """The comparison table: one row per real / derived test set × normalisation method."""
    comp = results.get("illumination_comparison") or {}
    header = ["test set", "normalisation", "median matches / pair", "median E inliers / pair", "pairs not OK",
              "median rot err [°]", "median dir err [°]", "frames normalised [%]", "drift, true step [%]"]
    rows = []
    for name, v in (comp.get("sets") or {}).items():
        for method, m in v["methods"].items():
            rows.append([f"{name} ({v['data']})", method + (" (preset)" if method == comp.get("preset") else ""),
                         _fmt(m["median_n_matches"], 1), _fmt(m["median_n_ransac_inliers"], 1),
                         f"{m['pairs_not_ok']} / {m['pairs']}", _fmt(m["median_rot_err_deg"], 3),
                         _fmt(m["median_tdir_err_deg"], 2), _fmt(100.0 * m["share_frames_normalised"], 0),
                         _fmt(m["drift_true_step_pct"], 2)])
    return header, rows


def _comparison_caption(results: dict) -> str:
    comp = results.get("illumination_comparison") or {}
    return (f"Each real / derived test set streamed through the feature stage (features.pair.PairStream) once per "
            f"normalisation, everything else as the feature dataset's preset ({comp.get('feature_preset')}; its own "
            f"setting is marked \"(preset)\"); {comp.get('seconds', 0.0):.0f} s in all. Medians per pair; E inliers: "
            "the essential matrix's RANSAC inliers; rotation and translation-direction error of each pair's E motion "
            "against the ground truth; frames normalised: the share given anything but none. Drift: each pair's E "
            "rotation and direction times the true step length, composed from the first true pose, no alignment, "
            "final position error in % of the true distance; a pair without an E pose (not OK) counts as zero "
            "rotation and straight ahead, as a plain geometric VO with no motion model would (the geometric "
            "baselines above carry the previous pair's motion instead). A method that normalised every frame as "
            "another did has that method's numbers (auto is none in daylight).")


def _fmt(v, digits=3) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{v:.{digits}f}"


def _matrix_rows(results: dict, key: str) -> tuple[list[str], list[list[str]]]:
    tests = list(results["test_sets"])
    header = ["method", "train"] + [f"{t} ({results['test_sets'][t]['data']})" for t in tests]
    rows = []
    for m in results["methods"]:
        trains = sorted({c["train"] for c in results["cells"] if c["method"] == m},
                        key=lambda t: ["open_road", "park", "night", "all"].index(t) if t in
                        ["open_road", "park", "night", "all"] else 9)
        for tr in trains:
            vals = {c["test"]: c[key] for c in results["cells"] if c["method"] == m and c["train"] == tr}
            rows.append([m + (" (oracle)" if results["methods"][m]["oracle"] else ""), tr] +
                        [_fmt(vals.get(t)) for t in tests])
    return header, rows


TABLES = [("ate_se3_m", "Metric ATE, SE(3) alignment [m]"), ("ate_sim3_m", "ATE after Sim(3) alignment [m]"),
          ("drift_pct", "Final drift, anchored at the first GT pose, no alignment [% of GT distance]"), ("speed_rmse_mps", "Speed RMSE [m/s]"),
          ("t_err_pct", "KITTI t_err [%] (paths ≥ 100 m)"), ("r_err_deg_per_100m", "KITTI r_err [°/100 m]"),
          ("t_rmse_pct", "Paper: RMSE of translation per pair [%]"), ("r_rmse_deg", "Paper: RMSE of rotation per pair [°]"),
          ("ms_per_frame", "Runtime per frame [ms] (prediction only)")]


def _markdown(results: dict) -> str:
    lines = ["# pairvo scenario generalization report", "",
             f"Generated {results['generated']}; feature preset `{results['feature_preset']}`; "
             f"wall time {results['wall_time_s']:.0f} s.", "", "## Goals", ""]
    for g in results["goals"]:
        lines.append(f"- {'MET' if g['met'] else 'NOT MET'}: {g['goal']} — "
                     + ", ".join(f"{k} {_fmt(v) if not isinstance(v, dict) else {kk: _fmt(vv) for kk, vv in v.items()}}"
                                 for k, v in g.items() if k not in ("goal", "met")))
    lines += ["", "## Methods", "", "| method | description |", "|---|---|"]
    lines += [f"| {m} | {v.get('description', '')} |" for m, v in results["methods"].items()]
    lines += ["", "## Generalization (mean cross-scenario ATE / mean in-scenario ATE; lower is better)", "",
              "| method | figure |", "|---|---|"]
    lines += [f"| {m} | {_fmt(v)} |" for m, v in results["generalization_ate"].items()]
    for key, title in TABLES:
        header, rows = _matrix_rows(results, key)
        lines += ["", f"## {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
    for title, header, rows, caption in _paper_tables(results):
        lines += _md_table(title, header, rows, caption)
    if results.get("illumination"):
        header, rows = _illumination_rows(results)
        lines += ["", f"## {ILLUMINATION_TITLE}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
    if results.get("illumination_comparison"):
        header, rows = _comparison_rows(results)
        lines += ["", f"## {COMPARISON_TITLE}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        lines += ["", _comparison_caption(results)]
    lines += ["", "## Notes", ""] + [f"- {n}" for n in results["notes"]] + [""]
    return "\n".join(lines)


def _img(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode()
    return f'<img alt="{html.escape(Path(path).stem)}" src="data:image/png;base64,{data}">'


def _html(results: dict, figures: dict[str, list[Path]]) -> str:
    esc = html.escape
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>pairvo scenario report</title><style>",
             "body{font-family:system-ui,sans-serif;margin:2em;max-width:1200px}table{border-collapse:collapse;"
             "margin:1em 0;font-size:13px}td,th{border:1px solid #ccc;padding:3px 7px;text-align:right}"
             "th{background:#f3f3f3}td:first-child,td:nth-child(2){text-align:left}img{max-width:100%;"
             "margin:.5em 0}.met{color:#176b2c}.miss{color:#a11}</style></head><body>",
             "<h1>pairvo scenario generalization report</h1>",
             f"<p>Generated {esc(results['generated'])}; feature preset <code>{esc(str(results['feature_preset']))}"
             f"</code>; wall time {results['wall_time_s']:.0f} s. Every column says whether its test data is "
             "real, derived or synthetic.</p><h2>Goals</h2><ul>"]
    for g in results["goals"]:
        cls = "met" if g["met"] else "miss"
        parts.append(f"<li class='{cls}'><b>{'MET' if g['met'] else 'NOT MET'}</b>: {esc(g['goal'])}</li>")
    parts.append("</ul><h2>Methods</h2><table><tr><th>method</th><th>description</th></tr>")
    parts += [f"<tr><td>{esc(m)}</td><td style='text-align:left'>{esc(v.get('description', ''))}</td></tr>"
              for m, v in results["methods"].items()]
    parts.append("</table><h2>Generalization figure</h2><table><tr><th>method</th><th>cross / in-scenario ATE</th></tr>")
    parts += [f"<tr><td>{esc(m)}</td><td>{_fmt(v)}</td></tr>" for m, v in results["generalization_ate"].items()]
    parts.append("</table>")
    def table(title: str, header: list, rows: list) -> None:
        parts.append(f"<h2>{esc(title)}</h2><table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in header) + "</tr>")
        parts.extend("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
        parts.append("</table>")

    for key, title in TABLES:
        table(title, *_matrix_rows(results, key))
    for title, header, rows, caption in _paper_tables(results):
        table(title, header, rows)
        if caption:
            parts.append(f"<p>{esc(caption)}</p>")
    if results.get("illumination"):
        table(ILLUMINATION_TITLE, *_illumination_rows(results))
    if results.get("illumination_comparison"):
        table(COMPARISON_TITLE, *_comparison_rows(results))
        parts.append(f"<p>{esc(_comparison_caption(results))}</p>")
    parts.append("<h2>Metric ATE matrices</h2>")
    parts += [_img(p) for p in figures["matrices"]]
    parts.append("<h2>Trajectories and error along the path</h2>")
    parts += [_img(p) for p in figures["trajectories"]]
    parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{esc(n)}</li>" for n in results["notes"]) + "</ul>")
    parts.append("</body></html>")
    return "\n".join(parts)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="scenario-report", description="Train what is missing and write the "
                                "scenario generalization report (report.html, report.md, results.json).")
    p.add_argument("--config", type=Path, default=REPO / "configs" / "report.yaml")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--features", type=Path, help="override the config's feature dataset")
    p.add_argument("--runs", type=Path, help="override the config's runs folder")
    p.add_argument("--camera-height", type=guards.positive_float, metavar="M",
                   help="the real clip's camera height above the road in metres (overrides real.camera_height_m; "
                        "rendered sequences carry their own)")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _main(args) -> int:
    setup_logging(args.verbose)
    conf = load_report_config(args.config)
    if args.features:
        conf["features"] = str(args.features.resolve())
    if args.runs:
        conf["runs"] = str(args.runs.resolve())
    if args.camera_height is not None:
        conf["real"] = {**(conf.get("real") or {}), "camera_height_m": args.camera_height}
    from pipelines.common.guards import refuse_output_among_inputs

    refuse_output_among_inputs(args.out, [args.config, conf.get("features"), conf.get("runs")])
    path = scenario_report(copy.deepcopy(conf), args.out)
    print(f"report: {path.resolve()}")
    return 0


def cli(argv=None) -> int:
    return run_cli(build_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
