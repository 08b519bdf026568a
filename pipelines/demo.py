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
from pathlib import Path

import yaml

from pipelines.common.cli import run as run_cli
from pipelines.common.cli import setup_logging
from core.errors import InputError

logger = logging.getLogger("pairvo.demo")

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = REPO / "configs" / "demo.yaml"


def load_demo_config(path: str | os.PathLike) -> dict:
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "demo config not found")
    conf = yaml.safe_load(path.read_text())
    if not isinstance(conf, dict) or "synth" not in conf or "report" not in conf:
        raise InputError(path, "expected a mapping with 'synth' and 'report' keys")
    return conf


def run_demo(conf: dict, out: Path | None = None, progress: bool = True, overwrite: bool = False) -> Path:
    """Run the chain; returns the path of ``report.html``. Finished stages are reused; a stage
    whose configuration changed (a new renderer or preset) is refused unless ``overwrite``, which
    re-renders what changed and re-extracts the demo's feature dataset whole."""
    from features.dataset import read_manifest

    from .extract_features import Source, extract_features, load_preset
    from .scenario_report import load_report_config, scenario_report
    from .synthesize import synthesize, synthesize_paired_night

    out = Path(out or conf.get("out", "outputs/demo")).resolve()
    seed, workers = int(conf.get("seed", 0)), int(conf.get("workers", 1))
    timings = {}

    t0 = time.perf_counter()
    sources = []
    paired_routes = {}   # paired night scenario -> the day scenario whose route it drives
    for run in conf["synth"]:
        render = synthesize_paired_night if run.get("night_route") else synthesize
        folder = render(run["scenario"], out / "synth", split=run["split"], sequences=int(run["sequences"]),
                        frames=int(run["frames"]), seed=seed, workers=workers, overwrite=overwrite,
                        progress=progress)
        scenario = folder.parent.name   # <scenario>_night for a paired night
        if run.get("night_route"):
            paired_routes[scenario] = run["scenario"]
        sources.append(Source(f"synthetic:{folder}", scenario, run["split"]))
    timings["render_s"] = time.perf_counter() - t0
    logger.info("rendered %d runs in %.0f s", len(conf["synth"]), timings["render_s"])

    t0 = time.perf_counter()
    fconf, chunk = load_preset(conf.get("preset", "sift"))
    if overwrite and read_manifest(out / "features") is not None:
        # the demo owns its dataset: re-extracted whole, so no sequence an earlier version wrote
        # (a real set the report no longer makes, say) is left to mix fingerprints with the new ones
        shutil.rmtree(out / "features")
    features = extract_features(fconf, sources, out / "features", chunk_frames=chunk, workers=workers,
                                overwrite=overwrite, progress=progress)
    timings["features_s"] = time.perf_counter() - t0
    logger.info("features in %.0f s", timings["features_s"])

    t0 = time.perf_counter()
    report_conf = load_report_config(REPO / conf["report"] if not Path(conf["report"]).is_absolute()
                                      else conf["report"])
    # the report's pairing contract: {night scenario: day scenario}, test split, sequence NN with NN
    if paired_routes:
        report_conf["paired_routes"] = {**paired_routes, **(report_conf.get("paired_routes") or {})}
    report_conf.update(conf.get("report_overrides") or {})
    report_conf.update(features=str(features), runs=str(out / "runs"), _dir=str(REPO))
    report = scenario_report(report_conf, out / "report")
    timings["report_s"] = time.perf_counter() - t0
    logger.info("render %.0f s, features %.0f s, training + report %.0f s", timings["render_s"],
                timings["features_s"], timings["report_s"])
    return report


def _main(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    from pipelines.common.guards import refuse_output_among_inputs

    refuse_output_among_inputs(args.out, [args.config])
    report = run_demo(load_demo_config(args.config), args.out, progress=not args.no_progress,
                      overwrite=args.overwrite)
    print(f"demo finished: open {report}")
    return 0


def cli(argv=None) -> int:
    p = argparse.ArgumentParser(prog="pairvo-demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="demo config (default configs/demo.yaml)")
    p.add_argument("--out", type=Path, help="output folder (default: the config's out)")
    p.add_argument("--overwrite", action="store_true",
                   help="re-render what a changed configuration (renderer) refuses and re-extract the feature "
                        "dataset whole (needed after a preset or feature-code change)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    return run_cli(p, _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
