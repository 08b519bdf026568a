"""``synthesize``: render synthetic monocular sequences with exact ground truth.

Writes ``OUT/<scenario>/<split>/<NN>/`` per sequence (KITTI layout plus depth, object ids and
``scene.json``); the library is :mod:`pairvo.pipelines.synth.sequences` (:func:`synthesize`,
:func:`synthesize_paired_night`).

    synthesize --scenario night --sequences 4 --frames 300 --split train --seed 0 --out data/synth
    synthesize --scenario open_road --night-route --split test --frames 120 --seed 0 --out data/synth
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence

from pairvo.core.errors import ConfigError
from pairvo.core.limits import MAX_SYNTH_FRAMES, MAX_SYNTH_SEQUENCES
from pairvo.core.scenarios import SCENARIOS
from pairvo.pipelines.common import guards
from pairvo.pipelines.common.cli import run as run_cli
from pairvo.pipelines.common.cli import setup_logging
from pairvo.pipelines.synth.config import Split, TrajectorySource
from pairvo.pipelines.synth.presets import load_synth_preset
from pairvo.pipelines.synth.sequences import synthesize, synthesize_paired_night

__all__ = ["cli", "synthesize", "synthesize_paired_night"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="synthesize", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", required=True, help=f"one of: {', '.join(SCENARIOS)}")
    p.add_argument(
        "--sequences",
        type=guards.int_at_least(1, high=MAX_SYNTH_SEQUENCES),
        default=1,
        help=f"1 to {MAX_SYNTH_SEQUENCES}",
    )
    p.add_argument(
        "--frames",
        type=guards.int_at_least(
            2, "two frames make the first pair", MAX_SYNTH_FRAMES, "render more sequences instead"
        ),
        default=100,
        help=f"frames per sequence, 2 to {MAX_SYNTH_FRAMES}",
    )
    p.add_argument("--split", default=Split.TRAIN.value, help="train | val | test")
    p.add_argument("--seed", type=guards.nonnegative_int, default=0)
    p.add_argument("--out", required=True, help="output root; sequences go to OUT/<scenario>/<split>/NN")
    p.add_argument("--workers", type=guards.workers, default=max(1, min(os.cpu_count() or 1, 4)))
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace sequences rendered with another config (only folders synthesize wrote: they hold its scene.json)",
    )
    p.add_argument(
        "--trajectory", choices=[s.value for s in TrajectorySource], help="override the preset's trajectory source"
    )
    p.add_argument("--preset-dir", help="folder of scenario presets (default configs/synth)")
    p.add_argument(
        "--night-route",
        action="store_true",
        help="render the paired night of the day --scenario instead: OUT/<scenario>_night/<split>/NN "
        "drives OUT/<scenario>/<split>/NN (same --seed, --frames, --split) along the same "
        "route and timing, camera mount, scene layout and traffic, under --night-preset's "
        "lighting (headlights, street lamps, gain, noise, blur); scene.json records "
        "paired_with",
    )
    p.add_argument(
        "--night-preset",
        default="night",
        help="with --night-route: the preset whose photometry lights the night (default night)",
    )
    p.add_argument(
        "--no-lamps",
        action="store_true",
        help="with --night-route: no street lamps (headlights only; exactly the day's geometry)",
    )
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _main(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    if not args.night_route and (args.no_lamps or args.night_preset != "night"):
        raise ConfigError("--night-preset and --no-lamps go with --night-route")
    overrides = {"trajectory": {"source": args.trajectory}} if args.trajectory else None
    kw = {"preset_dir": args.preset_dir} if args.preset_dir else {}
    conf = load_synth_preset(args.scenario, overrides=overrides, **kw)
    guards.check_outputs([guards.Output(args.out, folder=True)], [args.preset_dir, conf.trajectory.kitti_dir])
    # the paired night renders the day's routes again at night: the same job, its own photometry
    night = {"night": args.night_preset, "lamps": not args.no_lamps, **kw} if args.night_route else {}
    render = synthesize_paired_night if args.night_route else synthesize
    out = render(
        conf,
        args.out,
        args.split,
        args.sequences,
        args.frames,
        args.seed,
        args.workers,
        args.overwrite,
        progress=not args.no_progress,
        **night,
    )
    print(out)
    return 0


def cli(argv: Sequence[str] | None = None) -> int:
    return run_cli(build_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
