"""``make models``: build the shipped models from the corpus recipe, end to end.

Renders the corpus of ``configs/corpus.yaml`` (per scenario 12 × 400 training frames plus
validation and test sequences), extracts its FLANN_PSC-RANSAC features, trains every method of the
recipe on every train scenario with each seed and scores it everywhere (the corpus report), then
ships the chosen seed's LSTM of each scenario to ``models/pretrained/<name>/`` (``model.pt``,
``model.onnx``, ``card.json``). Every stage is keyed by fingerprint: an interrupted run resumes,
and a finished one is reused (:mod:`pairvo.pipelines.corpus`).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from pairvo import configs
from pairvo.core.errors import ConfigError
from pairvo.pipelines.common.cli import run as run_cli
from pairvo.pipelines.common.cli import setup_logging
from pairvo.pipelines.common.guards import Output, check_outputs

#: the recipe's name (``configs/corpus.yaml``, or ``$PAIRVO_CONFIGS``' own)
DEFAULT_CONFIG = "corpus"


def format_summary(folders: list[Path], seconds: float) -> str:
    """One line per shipped model: its stop rule and headline results (mean ± std over the seeds)."""
    lines = [f"make models finished in {seconds / 60:.1f} min; shipped:"]
    for folder in folders:
        card = json.loads((folder / "card.json").read_text())
        own = (card["results"]["test_sets"].get(card["name"]) or {}) if card["name"] != "all" else {}
        parts = [f"  {card['name']:<9} stop: {(card.get('stop') or {}).get('rule')}"]
        for key, unit in (("t_err_pct", "%"), ("r_err_deg_per_100m", "°/100 m")):
            mean, std = (own.get("mean") or {}).get(key), (own.get("std") or {}).get(key)
            if mean is not None:
                parts.append(f"{key} {mean:.2f}" + (f" ± {std:.2f}" if std is not None else "") + f" {unit}")
        for size, real in card["results"].get("real_stream", {}).items():
            parts.append(f"real clip {size}: drift {real['drift_pct']:.2f} %")  # size: <set>/scale_<s>
        lines.append(", ".join(parts))
    return "\n".join(lines)


def _main(args: argparse.Namespace) -> int:
    from pairvo.pipelines.corpus.chain import load_chain_config, run_chain
    from pairvo.pipelines.corpus.ship import ship_models, ship_root

    setup_logging(args.verbose)
    conf = load_chain_config(args.config, "corpus")
    if conf.ship is None:
        raise ConfigError(f"{args.config}: the corpus recipe has no ship: section (nothing to ship)")
    # every folder it writes, checked before the hour-long build: not an input, a folder, writable
    to = ship_root(conf, args.to)
    outputs = [
        Output(Path(args.out or conf.out), folder=True),
        Output(to, "--to", folder=True),
        *(Output(to / name, f"--to's {name}", folder=True) for name in conf.ship.names),
    ]
    check_outputs(outputs, [configs.config_path(None, args.config)])
    t0 = time.perf_counter()
    result = run_chain(conf, args.out, progress=not args.no_progress, overwrite=args.overwrite)
    folders = ship_models(conf, result, args.to)
    print(format_summary(folders, time.perf_counter() - t0))
    print(f"corpus report: {result.report}")
    return 0


def cli(argv=None) -> int:
    p = argparse.ArgumentParser(prog="build-models", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--config",
        default=DEFAULT_CONFIG,
        help="corpus recipe: a name in configs/ or a YAML path (default configs/corpus.yaml)",
    )
    p.add_argument(
        "--out", type=Path, help="output folder for renders, features, runs, report (default: the recipe's out)"
    )
    p.add_argument(
        "--to", type=Path, help="where the shipped folders go (default: the recipe's ship.to, models/pretrained)"
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="re-render what a changed configuration refuses and re-extract the feature dataset whole",
    )
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    return run_cli(p, _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
