"""extract-features: frame sequences → the Parquet feature dataset (matches + pairs tables).

The job: parse the options (``--source`` items and/or a ``--config`` job file, a ``--preset``),
read the preset (:func:`pairvo.features.preset.load_feature_preset`) and call
:func:`pairvo.pipelines.extraction.extract.extract_features`, which splits the work into chunks, skips
those already written with the same fingerprint and writes the manifest.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

from pairvo.core.errors import ConfigError
from pairvo.features.preset import load_feature_preset
from pairvo.pipelines.common import guards
from pairvo.pipelines.common.cli import run, setup_logging
from pairvo.pipelines.common.input_options import add_input_options, input_options
from pairvo.pipelines.extraction.extract import Engine, extract_features
from pairvo.pipelines.extraction.sources import KIND_OPTIONS, Source, load_job_file
from pairvo.pipelines.readers import split_source


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="extract-features", description=__doc__.splitlines()[0])
    p.add_argument(
        "--source",
        action="append",
        default=[],
        metavar="KIND:PATH",
        help="kitti:|tum:|euroc:|airsim:|video:|folder:|synthetic:|bag:PATH (repeatable; video: and folder: "
        "need --calib or --fx --fy --cx --cy; tum: and bag: take them too; bag: takes --topic)",
    )
    add_input_options(
        p, poses=True, applies_to=" (the video: and folder: sources of --source; the camera: tum: and bag: too)"
    )
    p.add_argument("--scenario", default="", help="scenario name (synthetic: default from scene.json)")
    p.add_argument("--split", default=None, help="split label for the sources (synthetic: from scene.json)")
    p.add_argument("--config", type=Path, help="YAML job file listing many sources (and optionally preset)")
    p.add_argument("--preset", default=None, help="preset name in configs/extract/ or a YAML file (default sift)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--workers", type=guards.workers, default=max(os.cpu_count() or 1, 1))
    p.add_argument("--engine", choices=[e.value for e in Engine], default=Engine.LOCAL.value)
    p.add_argument("--address", default=None, help="Ray cluster address (engine ray)")
    p.add_argument("--overwrite", action="store_true", help="redo sequences, replacing other fingerprints")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def command_line_sources(args: argparse.Namespace) -> list[Source]:
    """The ``--source`` items; the reading options go with each ``video:`` and ``folder:`` one
    (``--times``, ``--poses`` with the folders only), the camera options with the ``tum:`` and ``bag:``
    ones too (``--topic`` with the bags only), and one that no source takes is refused."""
    options = input_options(args)
    sources = []
    for spec in args.source:
        kind = split_source(spec)[0]
        takes = KIND_OPTIONS.get(kind, ()) if kind else ()
        sources.append(Source(spec, args.scenario, args.split, {k: v for k, v in options.items() if k in takes}))
    unused = [k for k in options if k != "pose_format" and not any(k in s.options for s in sources)]
    if unused:
        raise ConfigError(
            f"{' '.join('--' + k for k in unused)}: no --source takes it (the intrinsics: video:, folder:, "
            "tum: and bag: sources; --fps: video: and folder: sources; --times, --poses: folder: sources; "
            "--topic: bag: sources; a job file gives them per source)"
        )
    return sources


def _main(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    sources = command_line_sources(args)
    preset = args.preset
    if args.config is not None:
        more, job_preset = load_job_file(args.config)
        sources += more
        preset = preset or job_preset
    if not sources:
        raise ConfigError("no sources: give --source KIND:PATH or --config FILE")
    preset_file = Path(preset) if preset and Path(preset).suffix else None
    guards.check_outputs(
        [guards.Output(args.out, folder=True)],
        [args.config, preset_file, *(input_options(args).get(k) for k in ("calib", "times", "poses"))],
    )
    conf, chunk = load_feature_preset(preset or "sift")
    extract_features(
        conf,
        sources,
        args.out,
        chunk,
        args.workers,
        args.engine,
        args.address,
        args.overwrite,
        progress=not args.no_progress,
    )
    return 0


def cli(argv: Sequence[str] | None = None) -> int:
    return run(build_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
