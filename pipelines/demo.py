"""``make demo``: the main job on the built-in default, end to end.

1. render a small set of all three scenarios (``synthesize``), train/val/test splits, and the
   paired night of the open_road test sequence (``synthesize_paired_night``: scenario
   ``open_road_night``, its route, timing, mount, layout and traffic, at night);
2. extract FLANN_PSC-RANSAC features from every rendered sequence (``extract-features``);
3. the scenario report (``scenario-report``): trains the LSTM per scenario (and on all three)
   and the baselines, prepares the real KITTI 06 clip and its derived-night copies, evaluates
   every method everywhere and writes ``report.html``.

Every step is the library call its CLI makes, and every step reuses finished work, so a second
``make demo`` only redoes what changed. The steps and their sizes are in ``configs/demo.yaml``.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import configs
from core.config import Located, build, check_keys
from core.errors import InputError
from pipelines.common.cli import run as run_cli
from pipelines.common.cli import setup_logging
from pipelines.common.guards import refuse_output_among_inputs

logger = logging.getLogger("pairvo.demo")

#: the demo config's name (``configs/demo.yaml``, or ``$PAIRVO_CONFIGS``' own)
DEFAULT_CONFIG = "demo"


@dataclass(frozen=True)
class SynthRun:
    """One ``synth:`` entry: a synthesize call (``night_route``: the paired night of that route)."""

    #: a rendered scenario (:data:`core.scenarios.SCENARIOS`) or a synth config, as ``synthesize`` takes it
    scenario: str
    split: str
    sequences: int
    frames: int
    night_route: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "sequences", int(self.sequences))
        object.__setattr__(self, "frames", int(self.frames))


@dataclass(frozen=True)
class DemoConfig:
    """``configs/demo.yaml``: what the demo renders, extracts and reports."""

    #: one synthesize call per entry (disjoint trajectory windows and seeds per split)
    synth: tuple[SynthRun, ...]
    #: the report config: a name (``report``) or a YAML path (relative: to :func:`configs.checkout_root`)
    report: str
    #: synth/, features/, report/ and runs/ go here (relative: to the working directory)
    out: Path = Path("outputs/demo")
    seed: int = 0
    workers: int = 1
    #: the feature preset (``configs/extract/<preset>.yaml``)
    preset: str = "sift"
    #: top-level keys of the report config replaced for the demo (checked against its keys)
    report_overrides: Mapping[str, Any] | None = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "synth", tuple(self.synth))
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "workers", int(self.workers))
        object.__setattr__(self, "report", str(self.report))
        object.__setattr__(self, "report_overrides", self.report_overrides or {})


def load_demo_config(name: str | os.PathLike = DEFAULT_CONFIG) -> DemoConfig:
    """A demo config (a name in ``$PAIRVO_CONFIGS`` / configs/, or a YAML path), checked."""
    text = str(name)
    if (text.endswith((".yaml", ".yml")) or "/" in text or os.sep in text) and not Path(text).is_file():
        raise InputError(text, "demo config not found")
    path = configs.config_path(None, name)
    data = configs.load_yaml(path)
    if "synth" not in data or "report" not in data:
        raise InputError(path, "expected a mapping with 'synth' and 'report' keys")
    return build(DemoConfig, data, str(path))


def demo_report_config(conf: DemoConfig, features: Path, runs: Path, paired_routes: Mapping[str, str]):
    """The report config the demo runs: ``conf.report`` with the demo's pairing ({night scenario:
    day scenario}, merged under the file's own), ``report_overrides`` and its folders; relative
    paths taken from :func:`configs.checkout_root`."""
    # the report's config imports pyarrow.dataset and cv2: not for --help
    from pipelines.report.config import ReportConfig, read_report_mapping, report_config

    assert conf.report_overrides is not None  # DemoConfig.__post_init__ fills it
    root = configs.checkout_root()
    name = conf.report
    if (name.endswith((".yaml", ".yml")) or "/" in name or os.sep in name) and not Path(name).is_absolute():
        name = str(root / name)
    data = read_report_mapping(name)
    check_keys(conf.report_overrides, [f.name for f in ReportConfig.__dataclass_fields__.values()], "report_overrides")
    overridden = set(conf.report_overrides) | {"features", "runs"}
    merged = Located(
        {k: v for k, v in data.items()},
        data.source,
        {k: v for k, v in data.lines.items() if k not in overridden},
        data.line,
    )
    # the report's pairing contract: {night scenario: day scenario}, test split, sequence NN with NN
    if paired_routes:
        merged["paired_routes"] = {**paired_routes, **(data.get("paired_routes") or {})}
    merged.update(conf.report_overrides)
    merged.update(features=str(features), runs=str(runs))
    return report_config(merged, root)


def run_demo(conf: DemoConfig, out: Path | None = None, progress: bool = True, overwrite: bool = False) -> Path:
    """Run the chain; returns the path of ``report.html``. Finished stages are reused; a stage
    whose configuration changed (a new renderer or preset) is refused unless ``overwrite``, which
    re-renders what changed and re-extracts the demo's feature dataset whole."""
    # pyarrow.dataset, cv2, scipy and the renderer only when the demo runs, not for --help; the
    # report is looked up when called (a test replaces pipelines.report.build.scenario_report)
    from features.dataset import read_manifest
    from features.preset import load_preset
    from pipelines.dataset.extract import extract_features
    from pipelines.dataset.sources import Source
    from pipelines.report.build import scenario_report
    from pipelines.synthesize import synthesize, synthesize_paired_night

    out = Path(out or conf.out).resolve()
    timings = {}

    t0 = time.perf_counter()
    sources = []
    paired_routes = {}  # paired night scenario -> the day scenario whose route it drives
    for run in conf.synth:
        render = synthesize_paired_night if run.night_route else synthesize
        folder = render(
            run.scenario,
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
    fconf, chunk = load_preset(conf.preset)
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
    report = scenario_report(demo_report_config(conf, Path(features), out / "runs", paired_routes), out / "report")
    timings["report_s"] = time.perf_counter() - t0
    logger.info(
        "render %.0f s, features %.0f s, training + report %.0f s",
        timings["render_s"],
        timings["features_s"],
        timings["report_s"],
    )
    return report


def _main(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    conf = load_demo_config(args.config)
    refuse_output_among_inputs(args.out, [configs.config_path(None, args.config)])
    report = run_demo(conf, args.out, progress=not args.no_progress, overwrite=args.overwrite)
    print(f"demo finished: open {report}")
    return 0


def cli(argv=None) -> int:
    p = argparse.ArgumentParser(prog="pairvo-demo", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--config",
        default=DEFAULT_CONFIG,
        help="demo config: a name in configs/ or a YAML path (default configs/demo.yaml)",
    )
    p.add_argument("--out", type=Path, help="output folder (default: the config's out)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="re-render what a changed configuration (renderer) refuses and re-extract the feature "
        "dataset whole (needed after a preset or feature-code change)",
    )
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    return run_cli(p, _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
