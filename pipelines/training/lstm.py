"""Train (or reuse) one LSTM run: :func:`train_lstm` (a :class:`~.scenario.ScenarioConfig` in, a run
folder out).

A run folder is keyed by the fingerprint of everything that decides its content — the resolved
config, the model code (:func:`pairvo.models.feature_spec.code_version`), the feature dataset's fingerprint and
schema version, and the training sequences — so a second call with the same inputs reuses the
finished run instead of training again (``overwrite`` retrains). Training happens in a temporary
folder that is renamed when complete.
"""

from __future__ import annotations

import json
import logging
import signal
from pathlib import Path

import numpy as np

from pairvo.core.atomic import atomic_dir
from pairvo.core.config import fingerprint
from pairvo.core.errors import ConfigError, InputError
from pairvo.features.pair_tables import no_sequences, read_manifest
from pairvo.features.preset import load_feature_preset
from pairvo.models.data import FrameDrop, load_split
from pairvo.models.feature_spec import code_version, dataset_mismatch, feature_spec
from pairvo.pipelines.common import guards
from pairvo.pipelines.extraction.presets import refuse_mixed_presets, used_features

from .scenario import ScenarioConfig

logger = logging.getLogger("pairvo.train_lstm")


def run_fingerprint(conf: ScenarioConfig, manifest: dict, train_names: list[str], val_names: list[str]) -> str:
    """12 hex digits over what decides a run's content (not where it is read from or written)."""
    keyed = {k: v for k, v in conf.resolved().items() if k not in ("features", "runs")}
    return fingerprint(
        {
            "conf": keyed,
            "code": code_version(),
            "features": manifest.get("fingerprint"),
            "schema": manifest.get("schema_version"),
            "train": train_names,
            "val": val_names,
        },
        digits=12,
    )


def training_camera(manifest: dict, names: list[str]) -> dict | None:
    """The intrinsics (``fx fy cx cy width height``) of the training sequences ``names``
    (``scenario/sequence``), when they all share one camera; None when they differ."""
    cams = {
        json.dumps(e.get("intrinsics"), sort_keys=True)
        for e in manifest.get("sequences", [])
        if f"{e['scenario']}/{e['sequence']}" in set(names) and e.get("intrinsics")
    }
    return json.loads(cams.pop()) if len(cams) == 1 else None


def check_dataset_preset(manifest: dict, preset: str, features: Path, scenarios: list[str], splits: list[str]) -> None:
    """Refuse a feature dataset whose ``splits`` sequences of ``scenarios`` were not extracted with
    ``preset`` (a preset name or YAML path), by the one compatibility rule
    (:func:`pairvo.models.feature_spec.settings_differ`: by content; the preset's name and its chunk
    size do not count)."""
    want = load_feature_preset(preset)[0]
    entries = [e for e in manifest.get("sequences", []) if e.get("scenario") in scenarios and e.get("split") in splits]
    found = dataset_mismatch(want, manifest, entries)
    if found is not None:
        what = (
            f"differing: {', '.join(found.differing[:4])}"
            if found.have is not None
            else f"it records no extraction preset, fingerprint {found.fingerprint}"
        )
        raise InputError(
            features,
            f"{found.holder} was extracted with other settings than preset {str(preset)!r} ({what}), "
            f"which the scenario config asks for: re-extract with "
            f"extract-features --preset {preset}, or pass --preset any",
        )


def train_lstm(conf: ScenarioConfig, overwrite: bool = False, progress: bool = True) -> Path:
    """Train (or reuse) the run described by ``conf``; returns the run folder."""
    from pairvo.models.train import fit  # torch and lightning only when training

    features = Path(conf.features)
    runs_folder = guards.Output(Path(conf.runs), "the runs folder", folder=True)
    guards.refuse_output_among_inputs(runs_folder.path, [features, conf.source], runs_folder.option)
    manifest = read_manifest(features)
    if manifest is None:
        raise InputError(features, "no feature dataset here (no _manifest.json); run extract-features first")
    scenarios = list(conf.train_scenarios)
    # whatever --preset says (also "any"): one model, one preset's features
    refuse_mixed_presets(manifest, features, scenarios, [conf.splits.train, conf.splits.val], "training")
    if conf.preset not in (None, "any"):
        check_dataset_preset(manifest, conf.preset, features, scenarios, [conf.splits.train, conf.splits.val])
    tconf = conf.train_config()
    budget = conf.tokens_per_pair
    # pairs of real sources have no camera height of their own: this one (rendered ones carry theirs)
    height = conf.camera_height_m
    drop = FrameDrop(tconf.unreadable_frames, tconf.unreadable_run, tconf.seed) if tconf.unreadable_frames > 0 else None
    train = load_split(features, scenarios, conf.splits.train, budget, height, drop)
    val = load_split(features, scenarios, conf.splits.val, budget, height)
    if not train:
        raise no_sequences(features, conf.splits.train, scenarios)
    if not val:
        raise no_sequences(features, conf.splits.val, scenarios)
    for seq in train + val:
        if seq.target is None:
            raise InputError(features, f"sequence {seq.name} has no ground-truth motion to train on")
        bad = np.nonzero(~np.isfinite(seq.target).all(1))[0]
        if bad.size:
            raise InputError(features, f"sequence {seq.name}: ground-truth motion of pair {int(bad[0])} is NaN")

    # the preset that extracted these sequences, which the dataset's latest extraction may not be
    features_fp, feature_config = used_features(manifest, [s.name for s in train + val])
    fp = run_fingerprint(conf, {**manifest, "fingerprint": features_fp}, [s.name for s in train], [s.name for s in val])
    runs = Path(conf.runs)
    run_dir = runs / f"{conf.scenario}-{fp}"
    if (run_dir / "summary.json").is_file() and not overwrite:
        logger.info("reusing finished run %s (same fingerprint); --overwrite retrains", run_dir)
        return run_dir
    # writable only now it is needed: finished runs are reused from a read-only folder too
    guards.check_outputs([runs_folder])
    with atomic_dir(run_dir) as tmp:
        meta = {
            "feature_spec": feature_spec(budget, training_camera(manifest, [s.name for s in train])),
            "features_fingerprint": features_fp,
            "run_fingerprint": fp,
            "scenario": conf.scenario,
            "train_scenarios": scenarios,
            "scenario_config": conf.resolved(),
            "feature_config": feature_config,
        }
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
            interrupt.add_note(
                f"nothing was saved: a run folder is written only when training completes "
                f"(finished runs in {runs} are untouched); rerun the command to train again"
            )
            raise interrupt from None
        except KeyboardInterrupt as exc:  # before Lightning's loop took over
            exc.add_note(f"nothing was saved (finished runs in {runs} are untouched); rerun the command to train again")
            raise
        except Exception as exc:
            if type(exc).__name__ == "MisconfigurationException":  # a --trainer/--accelerator/… Lightning refused
                raise ConfigError(f"Lightning refuses the trainer options: {exc}") from None
            raise
        summary = {**result.summary, "scenario": conf.scenario, "run_fingerprint": fp, "features": str(features)}
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return run_dir
