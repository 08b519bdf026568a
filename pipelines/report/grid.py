"""The report's grid: every method trained on every train scenario, scored on every test set.

:func:`run_grid` trains what is missing (every trained artefact is keyed by a fingerprint and
reused), prepares the real test data (each real KITTI clip of ``real.clips`` resized to the
renderer's resolution, and the derived-night copies of the first; :mod:`pairvo.pipelines.report.data`),
then evaluates

* rows: method × train scenario (``open_road``, ``park``, ``night``, ``all``);
* columns: the synthetic test split of each scenario (and each paired night set the dataset
  holds), each real clip (``kitti_06``, ``kitti_01`` in the packaged config),
  ``kitti_derived_night_dim`` and ``kitti_derived_night_lit``;

and returns a :class:`~pairvo.pipelines.report.results.ReportResults` with the cells, the paper-shaped
sections, the illumination tables, each real clip's road-cue ratio, the figures and the timings.
Every number carries the kind of its test data: ``synthetic``, ``real`` or ``derived``.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.geometry import compose_relative
from pairvo.core.timing import StageClock
from pairvo.features.pair_tables import read_manifest
from pairvo.pipelines.report.config import ReportConfig
from pairvo.pipelines.report.data import feature_stage_timing, illumination, illumination_comparison, prepare_real_sets
from pairvo.pipelines.report.figures import report_figures
from pairvo.pipelines.report.methods import (
    DESCRIPTIONS,
    LstmMethod,
    fit_baselines_for,
    method_cost,
    shipped_method_for,
    train_lstm_for,
)
from pairvo.pipelines.report.paper import paper_sections
from pairvo.pipelines.report.results import ReportResults, goals, method_table, notes, now_utc
from pairvo.pipelines.report.road_cue import road_cue_ratios
from pairvo.pipelines.report.scoring import Cell, generalization, score
from pairvo.pipelines.report.spread import seed_spread
from pairvo.pipelines.training.scenario import load_scenario_config

logger = logging.getLogger("pairvo.report")


def test_scenarios_of(config: ReportConfig, manifest: dict) -> list[str]:
    """``test_scenarios``, then each ``paired_routes`` night set not among them whose test split the
    feature dataset holds (a paired night is a test set of its own, scored by every model)."""
    held = {e.get("scenario") for e in (manifest or {}).get("sequences", []) if e.get("split") == "test"}
    assert config.paired_routes is not None  # ReportConfig.__post_init__ fills it
    extra = [n for n in config.paired_routes if n in held]
    return list(dict.fromkeys([*config.test_scenarios, *extra]))


def load_test_sets(config: ReportConfig, manifest: dict, real_sets: list[str]) -> dict[str, list]:
    """{test set: its :class:`pairvo.pipelines.baselines.BaselineSequence` list}: the rendered test splits,
    then the real sets. Pairs without their own camera_height column (ground_plane's scale) take a
    scenario config's height for the rendered sets, ``real.camera_height_m`` for the real ones."""
    from pairvo.pipelines.baselines import load_baseline_sequences  # pairvo.pipelines.baselines imports torch

    assert config.real is not None  # ReportConfig.__post_init__ fills it
    budget = load_scenario_config(config.train_scenarios[0]).tokens_per_pair

    def scenario_height(sc: str) -> float:
        try:
            return load_scenario_config(sc).camera_height_m
        except (ConfigError, InputError):
            return DEFAULT_CAMERA_HEIGHT_M

    features = config.features
    test_sets = {
        sc: load_baseline_sequences(features, [sc], "test", budget, camera_height_m=scenario_height(sc))
        for sc in test_scenarios_of(config, manifest)
    }
    for name in real_sets:
        test_sets[name] = load_baseline_sequences(
            features, [name], "test", budget, camera_height_m=config.real.camera_height_m
        )
    return test_sets


@dataclass
class Evaluation:
    """What the train × test loop found: the cells, each sequence's estimated poses, each method's
    cost per train scenario, and the descriptions methods give of themselves (all of the first
    seed's models), and the cells of every seed (the spread over seeds)."""

    cells: list[Cell] = field(default_factory=list)
    #: (method, train scenario, sequence name) → (N + 1, 4, 4) estimated poses
    predictions: dict[tuple[str, str, str], np.ndarray] = field(default_factory=dict)
    #: {method: {train scenario: method_cost()}}
    costs: dict[str, dict[str, dict]] = field(default_factory=dict)
    descriptions: dict[str, str] = field(default_factory=dict)
    #: {seed: that seed's cells}; the first seed's are ``cells`` themselves, a later seed's hold the
    #: seeded methods only (a deterministic method is fitted and scored once)
    seed_cells: dict[int, list[Cell]] = field(default_factory=dict)
    #: the methods trained once per seed (the others are deterministic)
    seeded: set[str] = field(default_factory=set)
    #: lines for the report's notes (a shipped model that was not scored, and why)
    notes: list[str] = field(default_factory=list)


def score_method(
    config: ReportConfig, method, name: str, train: str, test_sets: dict[str, list], kinds: dict[str, str]
) -> tuple[list[Cell], dict[tuple[str, str, str], np.ndarray]]:
    """One fitted method scored on every test set → (its cells, {(name, train, sequence): (N + 1, 4, 4)
    estimated poses})."""
    cells, predictions = [], {}
    for test, seqs in test_sets.items():
        rows = []
        for seq in seqs:
            t0 = time.perf_counter()
            motion = method.predict(seq)
            seconds = time.perf_counter() - t0
            gt = compose_relative(seq.tensors.target.astype(np.float64))
            est = compose_relative(np.asarray(motion, dtype=np.float64))
            predictions[(name, train, seq.tensors.name)] = est
            rows.append(
                {
                    "sequence": seq.tensors.name,
                    "pairs": len(seq.tensors),
                    "ms_per_frame": 1e3 * seconds / max(len(seq.tensors), 1),
                    **score(gt, est, seq.tensors.timestamps, config.turn_threshold_deg_s),
                }
            )
        cells.append(Cell(name, train, test, kinds[test], rows))
    return cells, predictions


def evaluate(config: ReportConfig, test_sets: dict[str, list], kinds: dict[str, str]) -> Evaluation:
    """Train or fit every method on every train scenario and score it on every test set, once per
    seed of ``config.seeds`` for the seeded methods (pairvo_lstm; the baselines whose config has a
    seed), once for the deterministic ones. Everything but ``seed_cells`` is the first seed's."""
    found = Evaluation(seed_cells={s: [] for s in config.seeds})
    first = config.seeds[0]
    # the longest stage of a report (and of make models): a live line on a terminal
    bar = tqdm(
        total=len(config.train_scenarios) * len(config.seeds),
        desc="train and score",
        unit="scenario×seed",
        disable=not sys.stderr.isatty(),
        leave=False,
    )
    for train in config.train_scenarios:
        for seed in config.seeds:
            bar.set_postfix_str(f"{train}, seed {seed}")
            later = seed != first
            methods = fit_baselines_for(config, train, config.features, config.runs, seed=seed, seeded_only=later)
            if "pairvo_lstm" in config.methods:
                methods["pairvo_lstm"] = LstmMethod(train_lstm_for(config, train, config.features, config.runs, seed))
            if "pairvo_shipped" in config.methods and not later:  # loaded as shipped, never trained
                methods.update(shipped_method_for(config, train, found.notes))
            for method_name in config.methods:
                if method_name not in methods:
                    continue  # deterministic (a later seed: its first seed's cells are all there is) or not scored
                method = methods[method_name]
                cells, predictions = score_method(config, method, method_name, train, test_sets, kinds)
                found.seed_cells[seed] += cells
                logger.info(
                    "%s trained on %s (seed %d): evaluated on %d test sets", method_name, train, seed, len(test_sets)
                )
                if later:
                    found.seeded.add(method_name)
                    continue
                found.cells += cells
                found.predictions.update(predictions)
                found.costs.setdefault(method_name, {})[train] = method_cost(method_name, method)
                if not DESCRIPTIONS.get(method_name) and getattr(method, "description", None):
                    found.descriptions[method_name] = str(method.description)
            bar.update(1)
    bar.close()
    return found


def _without_shipped(methods: tuple[str, ...]) -> tuple[str, ...]:
    """``methods`` less pairvo_shipped (the goals' methods)."""
    return tuple(m for m in methods if m != "pairvo_shipped")


def run_grid(config: ReportConfig, out: Path) -> ReportResults:
    """Train what is missing, evaluate every method everywhere; the figures and the real sets'
    data go under ``out`` (``figures/``, ``data/``). → the results (nothing else is written)."""
    assert config.real is not None  # ReportConfig.__post_init__ fills it
    features, out = config.features, Path(out)
    if read_manifest(features) is None:
        raise InputError(features, "no feature dataset here (no _manifest.json); run extract-features first")
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    t_start = time.perf_counter()
    clock = StageClock()

    with clock.stage("real_sets"):
        real_sets = prepare_real_sets(config.real, features, out / "data")
    manifest = read_manifest(features)
    assert manifest is not None  # checked above; prepare_real_sets only adds to the dataset
    test_sets = load_test_sets(config, manifest, real_sets)
    real_kinds = config.real.set_kinds()
    kinds = {name: real_kinds.get(name, "synthetic") for name in test_sets}
    model_from_real = config.real_model_from
    with clock.stage("train_and_score"):
        found = evaluate(config, test_sets, kinds)
    with clock.stage("figures"):
        figures = report_figures(config, test_sets, found.predictions, found.cells, out / "figures", model_from_real)
    with clock.stage("illumination_comparison"):
        comparison = illumination_comparison(config.real, manifest, features, out / "data", real_sets, kinds)
    with clock.stage("feature_stage_timing"):
        feature_timing = feature_stage_timing(manifest, features, out / "data", real_sets, comparison)

    cells = [c.to_dict() for c in found.cells]
    gen = {m: generalization(found.cells, m) for m in config.methods}
    results = ReportResults(
        generated=now_utc(),
        wall_time_s=time.perf_counter() - t_start,
        features_fingerprint=manifest.get("fingerprint"),
        feature_preset=(manifest.get("config") or {}).get("name"),
        real_camera_height_m=config.real.camera_height_m,
        test_sets={
            name: {
                "data": kinds[name],
                "sequences": [s.tensors.name for s in seqs],
                "pairs": int(sum(len(s.tensors) for s in seqs)),
            }
            for name, seqs in test_sets.items()
        },
        methods=method_table(config, found.descriptions),
        generalization_ate=gen,
        # the goals compare the LSTM trained here with the baselines: the shipped model is neither
        goals=goals(dataclasses.replace(config, methods=_without_shipped(config.methods)), cells, gen, model_from_real),
        cells=cells,
        notes=[*notes(config), *found.notes],
        figures=figures,
        seed_spread=seed_spread(found.seed_cells, found.seeded, config.methods),
        road_cue=road_cue_ratios(test_sets, kinds, config.real.camera_height_m) or None,
    )
    results = dataclasses.replace(
        results, **paper_sections(results, config, model_from_real, found.costs, feature_timing)
    )
    with clock.stage("illumination"):
        ill = illumination(features, test_sets, kinds)
    stages = clock.take()
    logger.debug("report stages: %s", ", ".join(f"{k} {v:.1f} s" for k, v in stages.items()))
    return dataclasses.replace(results, illumination=ill, illumination_comparison=comparison, stage_seconds=stages)
