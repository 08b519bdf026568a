"""The chain of ``make demo`` and ``make models``: render → extract → the scenario report.

1. render every ``synth:`` entry (``synthesize``; ``night_route``: the paired night of that route,
   ``synthesize_paired_night``), train/val/test splits;
2. extract FLANN_PSC-RANSAC features from every rendered sequence (``extract-features``);
3. the scenario report (``scenario-report``): trains the LSTM per scenario (and on all three) and
   the baselines (per seed when the report config lists several), prepares the real KITTI clips
   (``real.clips``: 06 and 01) and the derived-night copies of the first, evaluates every method
   everywhere and writes ``report.html``.

Every step is the library call its CLI makes, and every step reuses finished work (by fingerprint),
so a second run only redoes what changed. The sizes are in the config: ``configs/demo.yaml`` (a few
minutes) or ``configs/corpus.yaml`` (the shipped models' corpus, whose ``ship:`` section
:mod:`pairvo.pipelines.corpus.ship` carries out).
"""

from __future__ import annotations

import logging
import os
import shutil
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pairvo import configs
from pairvo.core.config import Located, Range, build, check_keys, check_ranges
from pairvo.core.errors import FieldError, InputError
from pairvo.core.limits import MAX_SCALE, MAX_SYNTH_FRAMES, MAX_SYNTH_SEQUENCES, max_threads
from pairvo.core.scenarios import TRAIN_SCENARIOS

logger = logging.getLogger("pairvo.chain")


@dataclass(frozen=True)
class SynthRun:
    """One ``synth:`` entry: a synthesize call (``night_route``: the paired night of that route)."""

    #: a rendered scenario (:data:`pairvo.core.scenarios.SCENARIOS`) or a synth config, as ``synthesize`` takes it
    scenario: str
    split: Literal["train", "val", "test"]
    #: synthesize's own bounds (its --sequences and --frames)
    sequences: Annotated[int, Range(ge=1, le=MAX_SYNTH_SEQUENCES)]
    frames: Annotated[int, Range(ge=2, le=MAX_SYNTH_FRAMES)]
    night_route: bool = False
    #: section overrides of the scenario's preset, ``{photometry: {dusk_range: [0, 1]}, …}``
    #: (:func:`pairvo.pipelines.synth.presets.load_synth_preset`); they enter the render fingerprint
    overrides: Mapping[str, Mapping[str, Any]] | None = None

    def __post_init__(self) -> None:
        check_ranges(self)
        object.__setattr__(self, "sequences", int(self.sequences))
        object.__setattr__(self, "frames", int(self.frames))
        object.__setattr__(self, "overrides", {k: dict(v) for k, v in (self.overrides or {}).items()})


@dataclass(frozen=True)
class ShipConfig:
    """``ship:`` of ``configs/corpus.yaml``: which trained models become ``models/pretrained/<name>/``."""

    #: the training seed whose weights ship (every seed is scored; the card gives their spread)
    seed: Annotated[int, Range(ge=0)] = 0
    #: where the shipped folders go (relative: to :func:`configs.checkout_root`)
    to: Path = Path("models/pretrained")
    #: the train scenarios shipped, one model each
    names: tuple[str, ...] = TRAIN_SCENARIOS
    #: each real clip of the report (``real.clips``) is also run through the streaming session (vo-infer's
    #: path: frames resized to the model's resolution by its own rule) after a resize by each of these
    #: factors (1: as recorded, 1226×370 / 1241×376; 0.5: the half-size camera a user may have)
    real_scales: tuple[Annotated[float, Range(gt=0, le=MAX_SCALE)], ...] = (1.0, 0.5)

    def __post_init__(self) -> None:
        check_ranges(self)
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "to", Path(self.to))
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "real_scales", tuple(float(x) for x in self.real_scales))
        unknown = sorted(set(self.names) - set(TRAIN_SCENARIOS))
        if unknown:
            raise FieldError(
                "names", f"names unknown train scenario(s) {unknown}, expected some of {list(TRAIN_SCENARIOS)}"
            )


@dataclass(frozen=True)
class ChainConfig:
    """``configs/demo.yaml`` or ``configs/corpus.yaml``: what the chain renders, extracts, reports
    (and ships)."""

    #: one synthesize call per entry (disjoint trajectory windows and seeds per split)
    synth: tuple[SynthRun, ...]
    #: the report config: a name (``report``) or a YAML path (relative: to :func:`configs.checkout_root`)
    report: str
    #: synth/, features/, report/ and runs/ go here (relative: to the working directory)
    out: Path = Path("outputs/demo")
    seed: Annotated[int, Range(ge=0)] = 0  # the render seed
    workers: int = 1
    #: the feature preset (``configs/extract/<preset>.yaml``)
    preset: str = "sift"
    #: top-level keys of the report config replaced for the demo (checked against its keys)
    report_overrides: Mapping[str, Any] | None = field(default_factory=dict)
    #: make models only: the shipping stage (none: nothing is shipped)
    ship: ShipConfig | None = None

    def __post_init__(self) -> None:
        check_ranges(self)
        object.__setattr__(self, "synth", tuple(self.synth))
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "workers", int(self.workers))
        if not 1 <= self.workers <= max_threads():  # the bound of every command's --workers (this machine's)
            raise FieldError("workers", f"must be 1–{max_threads()} (four per core, at most 256), got {self.workers}")
        object.__setattr__(self, "report", str(self.report))
        object.__setattr__(self, "report_overrides", self.report_overrides or {})


@dataclass(frozen=True)
class ChainResult:
    """What :func:`run_chain` made: the report, the config it ran, the feature dataset and the
    seconds each stage took."""

    report: Path
    report_config: Any  # pairvo.pipelines.report.config.ReportConfig (imported when the chain runs)
    features: Path
    timings: dict[str, float]


def load_chain_config(name: str | os.PathLike, what: str = "demo") -> ChainConfig:
    """A chain config (a name in ``$PAIRVO_CONFIGS`` / configs/, or a YAML path), checked;
    ``what`` names it in errors (``demo``, ``corpus``)."""
    text = str(name)
    if (text.endswith((".yaml", ".yml")) or "/" in text or os.sep in text) and not Path(text).is_file():
        raise InputError(text, f"{what} config not found")
    path = configs.config_path(None, name)
    data = configs.load_yaml(path)
    if "synth" not in data or "report" not in data:
        raise InputError(path, "expected a mapping with 'synth' and 'report' keys")
    conf = build(ChainConfig, data, str(path))
    from pairvo.pipelines.synth.presets import load_synth_preset  # the renderer's config, not for --help

    for entry in data["synth"]:  # each entry's preset overrides, checked now (at their lines) as the run will
        if entry.get("overrides"):
            load_synth_preset(entry["scenario"], overrides=entry["overrides"])
    out = Path(conf.out)  # the report config with report_overrides, checked now as the report will
    chain_report_config(conf, out / "features", out / "report" / "runs", {})
    return conf


def chain_report_config(conf: ChainConfig, features: Path, runs: Path, paired_routes: Mapping[str, str]):
    """The report config the chain runs: ``conf.report`` with the chain's pairing ({night scenario:
    day scenario}, merged under the file's own), ``report_overrides`` and its folders; relative
    paths taken from :func:`configs.checkout_root`. An override's error names its own file and line
    (the chain config's)."""
    # the report's config imports pyarrow.dataset and cv2: not for --help
    from pairvo.pipelines.report.config import ReportConfig, read_report_mapping, report_config

    assert conf.report_overrides is not None  # ChainConfig.__post_init__ fills it
    root = configs.checkout_root()
    name = conf.report
    if (name.endswith((".yaml", ".yml")) or "/" in name or os.sep in name) and not Path(name).is_absolute():
        name = str(root / name)
    data = read_report_mapping(name)
    check_keys(conf.report_overrides, [f.name for f in ReportConfig.__dataclass_fields__.values()], "report_overrides")
    overrides = conf.report_overrides
    overridden = set(overrides) | {"features", "runs"}
    merged = Located(
        {k: v for k, v in data.items()},
        data.source,
        {**{k: v for k, v in data.lines.items() if k not in overridden}, **getattr(overrides, "lines", {})},
        data.line,
        # the overrides' own file for their keys, where the chain's YAML gave them (a Located mapping)
        {k: overrides.source for k in overrides} if isinstance(overrides, Located) and overrides.source else None,
    )
    # the report's pairing contract: {night scenario: day scenario}, test split, sequence NN with NN
    if paired_routes:
        merged["paired_routes"] = {**paired_routes, **(data.get("paired_routes") or {})}
    merged.update(conf.report_overrides)
    merged.update(features=str(features), runs=str(runs))
    return report_config(merged, root)


def run_chain(
    conf: ChainConfig, out: Path | None = None, progress: bool = True, overwrite: bool = False
) -> ChainResult:
    """Run the chain; returns the report (``report.html``) and what made it. Finished stages are
    reused; a stage whose configuration changed (a new renderer or preset) is refused unless
    ``overwrite``, which re-renders what changed and re-extracts the chain's feature dataset whole."""
    # pyarrow.dataset, cv2, scipy and the renderer only when the demo runs, not for --help; the
    # report is looked up when called (a test replaces pairvo.pipelines.report.build.scenario_report)
    from pairvo.features.pair_tables import read_manifest
    from pairvo.features.preset import load_feature_preset
    from pairvo.pipelines.extraction.extract import extract_features
    from pairvo.pipelines.extraction.sources import Source
    from pairvo.pipelines.report.build import scenario_report
    from pairvo.pipelines.synth.presets import load_synth_preset
    from pairvo.pipelines.synth.sequences import synthesize, synthesize_paired_night

    out = Path(out or conf.out).resolve()
    timings = {}

    t0 = time.perf_counter()
    sources = []
    paired_routes = {}  # paired night scenario -> the day scenario whose route it drives
    for run in conf.synth:
        render = synthesize_paired_night if run.night_route else synthesize
        scene = load_synth_preset(run.scenario, overrides=run.overrides) if run.overrides else run.scenario
        folder = render(
            scene,
            out / "synth",
            split=run.split,
            sequences=run.sequences,
            frames=run.frames,
            seed=conf.seed,
            workers=conf.workers,
            overwrite=overwrite,
            progress=progress,
        )
        scenario = folder.parent.name  # <scenario>_night for a paired night
        if run.night_route:
            paired_routes[scenario] = run.scenario
        sources.append(Source(f"synthetic:{folder}", scenario, run.split))
    timings["render_s"] = time.perf_counter() - t0
    logger.info("rendered %d runs in %.0f s", len(conf.synth), timings["render_s"])

    t0 = time.perf_counter()
    fconf, chunk = load_feature_preset(conf.preset)
    if overwrite and read_manifest(out / "features") is not None:
        # the demo owns its dataset: re-extracted whole, so no sequence an earlier version wrote
        # (a real set the report no longer makes, say) is left to mix fingerprints with the new ones
        shutil.rmtree(out / "features")
    features = extract_features(
        fconf,
        sources,
        out / "features",
        chunk_frames=chunk,
        workers=conf.workers,
        overwrite=overwrite,
        progress=progress,
    )
    timings["features_s"] = time.perf_counter() - t0
    logger.info("features in %.0f s", timings["features_s"])

    t0 = time.perf_counter()
    report_conf = chain_report_config(conf, Path(features), out / "runs", paired_routes)
    report = scenario_report(report_conf, out / "report")
    timings["report_s"] = time.perf_counter() - t0
    logger.info(
        "render %.0f s, features %.0f s, training + report %.0f s",
        timings["render_s"],
        timings["features_s"],
        timings["report_s"],
    )
    return ChainResult(report, report_conf, Path(features), timings)
