"""``make demo``: the main job on the built-in default, end to end.

Renders a small set of all three scenarios (train/val/test, and the paired night of the open_road
test sequence), extracts FLANN_PSC-RANSAC features, trains the LSTM per scenario and the
baselines briefly, and writes the scenario generalization report (:mod:`pairvo.pipelines.corpus.chain`;
the steps and their sizes are in ``configs/demo.yaml``). Finished work is reused, so a second
``make demo`` only redoes what changed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pairvo import configs
from pairvo.pipelines.common.cli import run as run_cli
from pairvo.pipelines.common.cli import setup_logging
from pairvo.pipelines.common.guards import Output, check_outputs
from pairvo.pipelines.corpus.chain import load_chain_config, run_chain

#: the demo config's name (``configs/demo.yaml``, or ``$PAIRVO_CONFIGS``' own)
DEFAULT_CONFIG = "demo"


def _main(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    conf = load_chain_config(args.config, "demo")
    check_outputs([Output(Path(args.out or conf.out), folder=True)], [configs.config_path(None, args.config)])
    result = run_chain(conf, args.out, progress=not args.no_progress, overwrite=args.overwrite)
    print(f"demo finished: open {result.report}")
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
