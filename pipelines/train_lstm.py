"""``train-lstm --scenario night``: train one LSTM motion model per scenario on the feature dataset.

Library entry point: :func:`train_lstm` (config in, run folder out). A run folder is keyed by
the fingerprint of everything that decides its content — the resolved config, the feature
dataset's fingerprint and schema version, and the training sequences — so a second call with
the same inputs reuses the finished run instead of training again (``--overwrite`` retrains).
Training happens in a temporary folder that is renamed when complete.
"""
from __future__ import annotations

import argparse
import copy
import hashlib
import json
import logging
import os
import signal
from dataclasses import fields
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pipelines.common import guards
from core.atomic import atomic_dir
from pipelines.common.cli import run as run_cli
from pipelines.common.cli import setup_logging
from core.errors import ConfigError, InputError

logger = logging.getLogger("pairvo.train_lstm")

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs" / "scenarios"


class Scenario(str, Enum):
    OPEN_ROAD = "open_road"
    PARK = "park"
    NIGHT = "night"
    ALL = "all"


def load_scenario_config(scenario: str | os.PathLike) -> dict[str, Any]:
    """``configs/scenarios/<name>.yaml`` (or a YAML path) as a dict."""
    path = Path(scenario)
    if path.suffix not in (".yaml", ".yml"):
        try:
            path = CONFIG_DIR / f"{Scenario(str(scenario)).value}.yaml"
        except ValueError:
            names = ", ".join(s.value for s in Scenario)
            raise ConfigError(f"unknown scenario {str(scenario)!r}, expected one of: {names} "
                              "(or a path to a scenario YAML file)") from None
    if not path.is_file():
        raise InputError(path, "scenario config not found")
    try:
        conf = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", None)
        raise InputError(path, f"invalid YAML: {getattr(exc, 'problem', exc)}",
                         line=None if line is None else line + 1) from None
    if not isinstance(conf, dict):
        raise InputError(path, "expected a mapping at the top level")
    for key in ("scenario", "train_scenarios", "features", "runs", "train"):
        if key not in conf:
            raise InputError(path, f"missing key {key!r}")
    conf.setdefault("splits", {"train": "train", "val": "val"})
    conf.setdefault("tokens_per_pair", 128)
    conf.setdefault("net", {})
    conf.setdefault("trainer", {})
    conf["_source"] = str(path)
    return conf


def _train_config(conf: dict):
    from models.train import TrainConfig

    allowed = {f.name for f in fields(TrainConfig)} - {"net", "trainer"}
    unknown = set(conf["train"]) - allowed
    if unknown:
        raise ConfigError(f"{conf.get('_source', '<config>')}: unknown train key(s) {sorted(unknown)}, "
                          f"expected some of {sorted(allowed)}")
    from models.data import default_net_config

    return TrainConfig(**conf["train"], net={**default_net_config(), **conf["net"]}, trainer=dict(conf["trainer"]))


def run_fingerprint(conf: dict, manifest: dict, train_names: list[str], val_names: list[str]) -> str:
    """Hash of what decides a run's content (not where it is written)."""
    keyed = {k: v for k, v in conf.items() if k not in ("features", "runs", "_source")}
    from models.data import code_version

    blob = json.dumps({"conf": keyed, "code": code_version(), "features": manifest.get("fingerprint"),
                       "schema": manifest.get("schema_version"), "train": train_names, "val": val_names},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def training_camera(manifest: dict, names: list[str]) -> dict | None:
    """The intrinsics (``fx fy cx cy width height``) of the training sequences ``names``
    (``scenario/sequence``), when they all share one camera; None when they differ."""
    cams = {json.dumps(e.get("intrinsics"), sort_keys=True) for e in manifest.get("sequences", [])
            if f"{e['scenario']}/{e['sequence']}" in set(names) and e.get("intrinsics")}
    return json.loads(cams.pop()) if len(cams) == 1 else None


def check_dataset_preset(manifest: dict, preset: str, features: Path, scenarios: list[str],
                         splits: list[str]) -> None:
    """Refuse a feature dataset whose ``splits`` sequences of ``scenarios`` were not extracted with
    ``preset`` (a preset name or YAML path, compared by content: the preset's name does not count)."""
    from features.pair import FeatureConfig

    from .extract_features import load_preset

    def flat(d: dict) -> dict:
        return {f"{k}.{kk}": vv for k, v in d.items() if k != "name"
                for kk, vv in (v.items() if isinstance(v, dict) else [("", v)])}

    want = flat(load_preset(preset)[0].to_dict())
    configs = manifest.get("configs") or {manifest.get("fingerprint"): {"config": manifest.get("config")}}
    for entry in manifest.get("sequences", []):
        if entry.get("scenario") not in scenarios or entry.get("split") not in splits:
            continue
        got = (configs.get(entry.get("fingerprint")) or {}).get("config")
        got_flat = {} if got is None else flat(FeatureConfig.from_dict(got, features).to_dict())
        diff = sorted(k.rstrip(".") for k in set(want) | set(got_flat) if want.get(k) != got_flat.get(k))
        if diff:
            raise InputError(features, f"sequence {entry.get('scenario')}/{entry.get('sequence')} was extracted with "
                                       f"other settings than preset {str(preset)!r} (differing: {', '.join(diff[:4])}), "
                                       f"which the scenario config asks for: re-extract with "
                                       f"extract-features --preset {preset}, or pass --preset any")


def train_lstm(conf: dict, overwrite: bool = False, progress: bool = True) -> Path:
    """Train (or reuse) the run described by ``conf``; returns the run folder."""
    from features.dataset import read_manifest
    from models.data import DEFAULT_CAMERA_HEIGHT, feature_spec, load_split
    from models.train import fit

    features = Path(conf["features"])
    guards.refuse_output_among_inputs(conf["runs"], [features, conf.get("_source")], "the runs folder")
    manifest = read_manifest(features)
    if manifest is None:
        raise InputError(features, "no feature dataset here (no _manifest.json); run extract-features first")
    if conf.get("preset") not in (None, "any"):
        check_dataset_preset(manifest, conf["preset"], features, list(conf["train_scenarios"]),
                             [conf["splits"]["train"], conf["splits"]["val"]])
    tconf = _train_config(conf)
    scenarios = list(conf["train_scenarios"])
    budget = int(conf["tokens_per_pair"])
    # pairs of real sources have no camera height of their own: this one (rendered ones carry theirs)
    height = float(conf.get("camera_height_m", DEFAULT_CAMERA_HEIGHT))
    train = load_split(features, scenarios, conf["splits"]["train"], budget, height)
    val = load_split(features, scenarios, conf["splits"]["val"], budget, height)
    if not train:
        raise InputError(features, f"no {conf['splits']['train']!r} sequences of scenario(s) {scenarios}")
    if not val:
        raise InputError(features, f"no {conf['splits']['val']!r} sequences of scenario(s) {scenarios}")
    for seq in train + val:
        if seq.target is None:
            raise InputError(features, f"sequence {seq.name} has no ground-truth motion to train on")
        bad = np.nonzero(~np.isfinite(seq.target).all(1))[0]
        if bad.size:
            raise InputError(features, f"sequence {seq.name}: ground-truth motion of pair {int(bad[0])} is NaN")

    fp = run_fingerprint(conf, manifest, [s.name for s in train], [s.name for s in val])
    runs = Path(conf["runs"])
    run_dir = runs / f"{conf['scenario']}-{fp}"
    if (run_dir / "summary.json").is_file() and not overwrite:
        logger.info("reusing finished run %s (same fingerprint); --overwrite retrains", run_dir)
        return run_dir
    with atomic_dir(run_dir) as tmp:
        resolved = {k: v for k, v in conf.items() if k != "_source"}
        meta = {"feature_spec": feature_spec(budget, training_camera(manifest, [s.name for s in train])), "features_fingerprint": manifest.get("fingerprint"),
                "run_fingerprint": fp, "scenario": conf["scenario"], "train_scenarios": scenarios,
                "scenario_config": resolved, "feature_config": manifest.get("config")}
        sigint = signal.getsignal(signal.SIGINT)
        try:
            result = fit(train, val, tconf, tmp, extra_meta=meta, progress=progress)
        except SystemExit as exc:
            # Lightning answers Ctrl-C (and SIGTERM, which pairvo raises as an interrupt) by tearing the
            # trainer down and calling sys.exit(1); give the interrupt back, saying what was kept
            # Lightning left Ctrl-C ignored: the caller's handler again (None: not set from Python)
            signal.signal(signal.SIGINT, signal.default_int_handler if sigint is None else sigint)
            if not isinstance(exc.__context__, KeyboardInterrupt):
                raise
            interrupt = exc.__context__
            interrupt.add_note(f"nothing was saved: a run folder is written only when training completes "
                               f"(finished runs in {runs} are untouched); rerun the command to train again")
            raise interrupt from None
        except KeyboardInterrupt as exc:   # before Lightning's loop took over
            exc.add_note(f"nothing was saved (finished runs in {runs} are untouched); rerun the command to train again")
            raise
        except Exception as exc:
            if type(exc).__name__ == "MisconfigurationException":   # a --trainer/--accelerator/… Lightning refused
                raise ConfigError(f"Lightning refuses the trainer options: {exc}") from None
            raise
        summary = {**result.summary, "scenario": conf["scenario"], "run_fingerprint": fp,
                   "features": str(features)}
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return run_dir


def _yaml_value(option: str, item: str, value: str):
    try:
        return yaml.safe_load(value)
    except yaml.YAMLError:
        raise ConfigError(f"{option} {item!r}: the value is not a YAML scalar, list or mapping") from None


def apply_overrides(conf: dict, args: argparse.Namespace) -> dict:
    conf = copy.deepcopy(conf)
    if args.features:
        conf["features"] = str(args.features)
    if args.runs:
        conf["runs"] = str(args.runs)
    if args.preset:
        conf["preset"] = args.preset
    for key, value in (("max_epochs", args.epochs), ("threshold", args.threshold), ("seed", args.seed),
                       ("lr", args.lr), ("patience", args.patience), ("batch_size", args.batch_size)):
        if value is not None:
            conf["train"][key] = value
    for key in ("accelerator", "devices", "strategy", "num_nodes", "precision"):
        value = getattr(args, key)
        if value is not None:
            conf["trainer"][key] = int(value) if key in ("num_nodes",) or (key == "devices" and value.isdigit()) else value
    for item in args.trainer or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"--trainer expects KEY=VALUE, got {item!r}")
        conf["trainer"][key] = _yaml_value("--trainer", item, value)
    for item in args.net or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"--net expects KEY=VALUE, got {item!r}")
        conf["net"][key] = _yaml_value("--net", item, value)
    return conf


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="train-lstm",
        description="Train pairvo's LSTM motion model on one scenario's matched-pair sentences "
                    "(Adam, lr 0.003, threshold early stopping with patience and max-epoch guards).")
    p.add_argument("--scenario", required=True,
                   help="open_road, park, night or all (configs/scenarios/<name>.yaml), or a YAML path")
    p.add_argument("--features", type=Path, help="feature dataset folder (overrides the config)")
    p.add_argument("--runs", type=Path, help="folder for run folders (overrides the config)")
    p.add_argument("--preset", help="feature preset the dataset must have been extracted with (overrides the "
                                    "config's preset:; 'any' accepts whatever extracted it)")
    p.add_argument("--epochs", type=guards.int_at_least(1, "training needs at least one epoch"),
                   help="maximum epochs (guard)")
    p.add_argument("--threshold", type=guards.nonnegative_float, help="stop once the monitored loss is below this")
    p.add_argument("--patience", type=guards.nonnegative_int, help="epochs without improvement before stopping (0: off)")
    p.add_argument("--lr", type=guards.positive_float, help="Adam learning rate (default 0.003)")
    p.add_argument("--batch-size", type=guards.positive_int)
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
    conf = apply_overrides(load_scenario_config(args.scenario), args)
    run_dir = train_lstm(conf, overwrite=args.overwrite, progress=not args.no_progress)
    summary = json.loads((run_dir / "summary.json").read_text())
    print(f"run folder: {run_dir}")
    print(f"stopped by {summary['stop']['rule']} after {summary['epochs_run']} epochs, "
          f"best val_loss {summary['best_val_loss']:.5g}, {summary['parameters']} parameters, "
          f"{summary['wall_time_s']:.1f} s")
    return 0


def cli(argv=None) -> int:
    return run_cli(build_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
