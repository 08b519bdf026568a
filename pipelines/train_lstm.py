"""``train-lstm --scenario night``: train one LSTM motion model per scenario on the feature dataset.

The job: parse the options, read the scenario config (:func:`pairvo.pipelines.training.scenario.load_scenario_config`),
lay the options over it and call :func:`pairvo.pipelines.training.lstm.train_lstm` (config in, run folder out;
a run with the same fingerprint is reused, ``--overwrite`` retrains).
"""

from __future__ import annotations

import argparse
import inspect
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pairvo.configs import parse_yaml
from pairvo.core.config import closest, where
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.scenarios import ALL, SCENARIOS
from pairvo.models.train_config import MAX_BATCH_SIZE, MAX_LR
from pairvo.pipelines.common import guards
from pairvo.pipelines.common.cli import run as run_cli
from pairvo.pipelines.common.cli import setup_logging
from pairvo.pipelines.training.lstm import train_lstm
from pairvo.pipelines.training.scenario import ScenarioConfig, check_net_options, load_scenario_config


def _yaml_value(option: str, item: str, value: str):
    try:
        return parse_yaml(value, option)
    except InputError:
        raise ConfigError(f"{option} {item!r}: the value is not a YAML scalar, list or mapping") from None


def _key_values(option: str, items: list[str] | None) -> dict[str, Any]:
    """``--trainer``/``--net`` ``KEY=VALUE`` items → {key: YAML value}, each checked as a config
    file's key is (unknown key with the closest one, wrong type, out of range), naming the item."""
    out = {}
    check = check_net_options if option == "--net" else check_trainer_options
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"{option} expects KEY=VALUE, got {item!r}")
        out[key] = _yaml_value(option, item, value)
        check({key: out[key]}, f"{option} {item}")
    return out


#: Trainer arguments train-lstm sets itself, and the option that sets each (None: none)
OWN_TRAINER_ARGS = {"max_epochs": "--epochs", "logger": None, "callbacks": None}


def check_trainer_options(trainer: Mapping[str, Any], source: str | None = None) -> None:
    """ConfigError for a key that is not a Lightning ``Trainer`` argument (naming the closest) or
    one train-lstm sets itself; ``source``: where the keys came from. Imports Lightning (only
    when there is a key to check)."""
    if not trainer:
        return
    import lightning  # the signature is the list of what a Trainer takes

    valid = [k for k in inspect.signature(lightning.Trainer.__init__).parameters if k != "self"]
    for key in trainer:
        if key in OWN_TRAINER_ARGS:
            use = OWN_TRAINER_ARGS[key]
            raise ConfigError(
                f"{where(trainer, key, source)}: trainer {key!r} is set by train-lstm" + (f": use {use}" if use else "")
            )
        if key not in valid:
            raise ConfigError(
                f"{where(trainer, key, source)}: unknown Lightning Trainer argument {key!r}{closest(key, valid)}; "
                "see lightning.Trainer for the arguments"
            )


def apply_overrides(conf: ScenarioConfig, args: argparse.Namespace) -> ScenarioConfig:
    """The scenario config with the command line's options over it."""
    train = {
        key: value
        for key, value in (
            ("max_epochs", args.epochs),
            ("threshold", args.threshold),
            ("seed", args.seed),
            ("lr", args.lr),
            ("patience", args.patience),
            ("batch_size", args.batch_size),
        )
        if value is not None
    }
    trainer = {}
    for key in ("accelerator", "devices", "strategy", "num_nodes", "precision"):
        value = getattr(args, key)
        if value is not None:
            trainer[key] = int(value) if key in ("num_nodes",) or (key == "devices" and value.isdigit()) else value
    trainer.update(_key_values("--trainer", args.trainer))
    return conf.override(
        features=args.features,
        runs=args.runs,
        preset=args.preset or None,
        train=train,
        net=_key_values("--net", args.net),
        trainer=trainer,
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="train-lstm",
        description="Train pairvo's LSTM motion model on one scenario's matched-pair sentences "
        "(Adam, lr 0.003, threshold early stopping with patience and max-epoch guards).",
    )
    p.add_argument(
        "--scenario",
        required=True,
        help=f"{', '.join(SCENARIOS)} or {ALL} (configs/scenarios/<name>.yaml), or a YAML path",
    )
    p.add_argument("--features", type=Path, help="feature dataset folder (overrides the config)")
    p.add_argument("--runs", type=Path, help="folder for run folders (overrides the config)")
    p.add_argument(
        "--preset",
        help="feature preset the dataset must have been extracted with (overrides the "
        "config's preset:; 'any' accepts whatever extracted it)",
    )
    p.add_argument(
        "--epochs", type=guards.int_at_least(1, "training needs at least one epoch"), help="maximum epochs (guard)"
    )
    p.add_argument(
        "--threshold",
        type=guards.nonnegative_float,
        help="stop once the monitored loss is below this (on the scenario config's threshold_scale: "
        "absolute, or initial = the loss over the untrained model's)",
    )
    p.add_argument(
        "--patience", type=guards.nonnegative_int, help="epochs without improvement before stopping (0: off)"
    )
    p.add_argument(
        "--lr", type=guards.float_in(0.0, MAX_LR, why="Adam diverges above"), help="Adam learning rate (default 0.003)"
    )
    p.add_argument("--batch-size", type=guards.int_at_least(1, high=MAX_BATCH_SIZE), help=f"1 to {MAX_BATCH_SIZE}")
    p.add_argument("--seed", type=guards.nonnegative_int)
    g = p.add_argument_group("Lightning trainer (the same command trains on a GPU or many)")
    g.add_argument("--accelerator", help="cpu, gpu, auto, …")
    g.add_argument("--devices", help="number of devices or a list")
    g.add_argument("--strategy", help="ddp, …")
    g.add_argument("--num-nodes", dest="num_nodes", type=guards.positive_int)
    g.add_argument("--precision", help="32-true, bf16-mixed, …")
    g.add_argument("--trainer", action="append", metavar="KEY=VALUE", help="any other Trainer argument")
    p.add_argument("--net", action="append", metavar="KEY=VALUE", help="a MotionNet option, e.g. lstm_hidden=96")
    p.add_argument("--overwrite", action="store_true", help="retrain even if a run with this fingerprint exists")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _main(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    conf = load_scenario_config(args.scenario)
    check_trainer_options(conf.train.trainer, conf.source)  # the file's; apply_overrides checks the options'
    conf = apply_overrides(conf, args)
    run_dir = train_lstm(conf, overwrite=args.overwrite, progress=not args.no_progress)
    summary = json.loads((run_dir / "summary.json").read_text())
    print(f"run folder: {run_dir}")
    print(
        f"stopped by {summary['stop']['rule']} after {summary['epochs_run']} epochs, "
        f"best val_loss {summary['best_val_loss']:.5g}, {summary['parameters']} parameters, "
        f"{summary['wall_time_s']:.1f} s"
    )
    return 0


def cli(argv=None) -> int:
    return run_cli(build_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
