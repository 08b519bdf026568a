"""``scenario-report``: every method trained on every scenario, scored on every scenario and on
real KITTI — the generalization report (``report.html``, ``report.md`` and ``results.json``).

The job reads the report config (:mod:`pairvo.pipelines.report.config`; relative paths are taken from
the working directory), applies the command line's overrides and calls
:func:`pairvo.pipelines.report.build.scenario_report` (the grid: :mod:`pairvo.pipelines.report.grid`).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from pairvo.pipelines.common import guards
from pairvo.pipelines.common.cli import run as run_cli
from pairvo.pipelines.common.cli import setup_logging
from pairvo.pipelines.common.input_options import add_camera_height_option


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="scenario-report",
        description="Train what is missing and write the "
        "scenario generalization report (report.html, report.md, results.json).",
    )
    p.add_argument(
        "--config", default="report", help="report config: a name in configs/ (default: report) or a YAML path"
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--features", type=Path, help="override the config's feature dataset")
    p.add_argument("--runs", type=Path, help="override the config's runs folder")
    add_camera_height_option(
        p, "for the real clips (overrides real.camera_height_m; rendered sequences carry their own)"
    )
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _main(args: argparse.Namespace) -> int:
    # the report's modules import pyarrow.dataset, cv2 and scipy: not for --help
    from pairvo.pipelines.report.build import REPORT_FILES as FILES
    from pairvo.pipelines.report.build import scenario_report
    from pairvo.pipelines.report.config import load_report_config, report_config_path

    setup_logging(args.verbose)
    config = load_report_config(args.config)
    if args.features:
        config = dataclasses.replace(config, features=args.features.resolve())
    if args.runs:
        config = dataclasses.replace(config, runs=args.runs.resolve())
    if args.camera_height_m is not None:
        assert config.real is not None  # ReportConfig.__post_init__ fills it
        config = dataclasses.replace(
            config, real=dataclasses.replace(config.real, camera_height_m=args.camera_height_m)
        )
    report = [guards.Output(args.out, folder=True), *(guards.Output(args.out / f, f"--out's {f}") for f in FILES)]
    guards.check_outputs(report, [report_config_path(args.config), config.features, config.runs])
    path = scenario_report(config, args.out)
    print(f"report: {path.resolve()}")
    return 0


def cli(argv=None) -> int:
    return run_cli(build_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
