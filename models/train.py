"""Fit a :class:`~pairvo.models.net.MotionNet` on sequences of sentences and write a run folder.

A run folder holds::

    model.pt          the plain module: config, weights + normalisation, feature spec (no Lightning needed)
    best.ckpt         Lightning's best checkpoint (by the monitored loss)
    config.yaml       the resolved configuration
    metrics.csv       per-epoch losses (Lightning's CSV logger)
    loss_curve.png    train and validation loss per epoch
    summary.json      validation metrics, the stop rule that fired, wall time, parameter count
"""

from __future__ import annotations

import csv
import io
import json
import logging
import os
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import lightning as L
import numpy as np
import torch
import yaml
from lightning.pytorch.callbacks import EarlyStopping, ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger

from pairvo.core.atomic import atomic_file, atomic_write_bytes
from pairvo.core.errors import ConfigError

from .lit import LitMotionModel, ThresholdStopping, stop_reason
from .logs import quiet_third_party
from .net import MotionNet, MotionNetConfig, count_parameters
from .train_config import TrainConfig
from .windows import SentenceDataModule, SequenceTensors, normalization_stats

logger = logging.getLogger("pairvo.train")


@dataclass
class TrainResult:
    run_dir: Path
    model_path: Path
    summary: dict


def save_model(path: Path, net: MotionNet, extra: dict) -> Path:
    """The plain module with everything inference needs (atomic write). Saved through a buffer:
    torch names the archive inside after the file it writes, and the temporary file's random name
    would make two saves of the same model differ."""
    buffer = io.BytesIO()
    torch.save({"config": net.cfg.to_dict(), "state_dict": net.state_dict(), **extra}, buffer)
    atomic_write_bytes(path, buffer.getvalue())
    return Path(path)


def load_model(path: str | os.PathLike) -> tuple[MotionNet, dict]:
    """Load ``model.pt`` (or a run folder containing it) → (module in eval mode, its metadata)."""
    path = Path(path)
    if path.is_dir():
        path = path / "model.pt"
    blob = torch.load(path, map_location="cpu", weights_only=False)
    cfg = dict(blob["config"])
    for key in ("prior_rot_idx", "prior_dir_idx"):
        cfg[key] = tuple(cfg[key])
    net = MotionNet(MotionNetConfig(**cfg))
    net.load_state_dict(blob["state_dict"])
    net.eval()
    return net, {k: v for k, v in blob.items() if k not in ("config", "state_dict")}


def plot_loss_curves(metrics_csv: Path, out: Path) -> Path:
    import matplotlib  # only when plotting

    matplotlib.use("Agg")  # headless: files only, never a window
    import matplotlib.pyplot as plt

    series: dict[str, dict[int, float]] = {"train_loss": {}, "val_loss": {}}
    with open(metrics_csv) as fh:
        for row in csv.DictReader(fh):
            for key in series:
                if row.get(key):
                    series[key][int(row["epoch"])] = float(row[key])
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, values in series.items():
        if values:
            ax.plot(list(values), list(values.values()), marker=".", label=key.replace("_", " "))
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (translation MSE + κ·rotation MSE)")
    ax.grid(alpha=0.3)
    ax.legend()
    try:
        with atomic_file(out) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    finally:
        plt.close(fig)
    return Path(out)


def _validation_loss(lit: LitMotionModel, data: SentenceDataModule, conf: TrainConfig) -> float:
    """Mean ``conf.monitor`` of ``lit`` over the validation windows, without training (eval mode)."""
    trainer = L.Trainer(
        accelerator="cpu",
        devices=1,
        logger=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        enable_checkpointing=False,
    )
    out = trainer.validate(lit, datamodule=data, verbose=False)
    return float(out[0][conf.monitor]) if out and conf.monitor in out[0] else float("inf")


def _check_splits(train: list[SequenceTensors], val: list[SequenceTensors]) -> None:
    """Raise ValueError for an empty split or a sequence without finite ground-truth motion; returns None."""
    if not train:
        raise ValueError("the training split has no sequences")
    if not val:
        raise ValueError("the validation split has no sequences")
    for s in train + val:
        if s.target is None:
            raise ValueError(f"sequence {s.name} has no ground-truth motion to train on")
        if not np.isfinite(s.target).all():
            bad = int(np.nonzero(~np.isfinite(s.target).all(1))[0][0])
            raise ValueError(f"sequence {s.name}: ground-truth motion of pair {bad} is NaN or inf")


def _untrained_model(train: list[SequenceTensors], conf: TrainConfig) -> LitMotionModel:
    """The untrained model for ``train``'s token and pair widths, its inputs normalised on ``train``."""
    net_cfg = {**conf.net, "token_dim": int(train[0].tokens.shape[-1]), "pair_dim": int(train[0].pairs.shape[-1])}
    lit = LitMotionModel(
        net_cfg,
        lr=conf.lr,
        kappa=conf.kappa,
        weight_decay=conf.weight_decay,
        log_step_weight=conf.log_step_weight,
        rule_deviation_weight=conf.rule_deviation_weight,
    )
    lit.net.set_normalization(**normalization_stats(train))
    return lit


@dataclass
class _Fitting:
    """The Lightning trainer of one run and the callbacks and logger whose state :func:`fit` reads afterwards."""

    trainer: L.Trainer
    threshold: ThresholdStopping
    patience: EarlyStopping | None
    checkpoint: ModelCheckpoint
    ckpt_dir: Path
    csv_logger: CSVLogger


def _make_trainer(conf: TrainConfig, run_dir: Path, progress: bool) -> _Fitting:
    """The trainer with the three stop rules, the best-checkpoint keeper (in ``run_dir/checkpoints``) and
    the CSV logger (in ``run_dir/logs``). ConfigError when Lightning refuses the user's ``conf.trainer`` options."""
    threshold = ThresholdStopping(conf.monitor, conf.threshold, conf.threshold_scale)
    patience = EarlyStopping(conf.monitor, patience=conf.patience, mode="min") if conf.patience else None
    ckpt_dir = run_dir / "checkpoints"
    checkpoint = ModelCheckpoint(
        dirpath=ckpt_dir, filename="best", monitor=conf.monitor, mode="min", save_top_k=1, enable_version_counter=False
    )
    csv_logger = CSVLogger(run_dir, name="", version="logs")
    trainer_kwargs = {
        "accelerator": "cpu",
        "devices": 1,
        "deterministic": True,
        "enable_progress_bar": progress,
        "enable_model_summary": False,
        "log_every_n_steps": 1,
        **conf.trainer,
    }
    try:
        trainer = L.Trainer(
            max_epochs=conf.max_epochs,
            logger=csv_logger,
            callbacks=[threshold, checkpoint] + ([patience] if patience else []),
            **trainer_kwargs,
        )
    except (TypeError, ValueError) as exc:  # `--devices banana`, `--precision 7`: the user's options
        raise ConfigError(f"Lightning refuses the trainer options {conf.trainer}: {exc}") from None
    return _Fitting(trainer, threshold, patience, checkpoint, ckpt_dir, csv_logger)


def _keep_best(
    lit: LitMotionModel, init_state: dict, init_val: float, run: _Fitting, run_dir: Path
) -> tuple[LitMotionModel, float, bool]:
    """The model to keep → (it, the best epoch's validation score, whether it is the untrained model).

    The untrained model (``init_state``, validation loss ``init_val``) wins ties. Writes the kept model
    as ``run_dir/best.ckpt`` and removes Lightning's checkpoint folder."""
    checkpoint = run.checkpoint
    best = (
        LitMotionModel.load_from_checkpoint(checkpoint.best_model_path, map_location="cpu")
        if checkpoint.best_model_path
        else lit
    )
    best_score = float(checkpoint.best_model_score) if checkpoint.best_model_score is not None else float("inf")
    kept_initial = init_val <= best_score
    best_ckpt = run_dir / "best.ckpt"
    if kept_initial:
        logger.info(
            "the untrained model (the road-plane rule) has the lowest validation loss: %.5f <= %.5f",
            init_val,
            best_score,
        )
        lit.load_state_dict(init_state)
        run.trainer.save_checkpoint(best_ckpt)  # best.ckpt is always the model kept
        best = lit
    elif checkpoint.best_model_path:
        shutil.move(checkpoint.best_model_path, best_ckpt)
    shutil.rmtree(run.ckpt_dir, ignore_errors=True)
    return best, best_score, kept_initial


def _collect_metrics(csv_logger: CSVLogger, run_dir: Path) -> Path:
    """Move the logger's per-epoch ``metrics.csv`` into ``run_dir`` (its folder removed) and plot it as
    ``loss_curve.png``; returns the moved ``metrics.csv``."""
    metrics_csv = run_dir / "metrics.csv"
    shutil.move(str(Path(csv_logger.log_dir) / "metrics.csv"), metrics_csv)
    shutil.rmtree(csv_logger.log_dir, ignore_errors=True)
    plot_loss_curves(metrics_csv, run_dir / "loss_curve.png")
    return metrics_csv


def _summary(
    run: _Fitting,
    conf: TrainConfig,
    *,
    reason: dict,
    best: LitMotionModel,
    best_score: float,
    init_val: float,
    kept_initial: bool,
    wall: float,
    train: list[SequenceTensors],
    val: list[SequenceTensors],
) -> dict:
    """The content of ``summary.json``: the stop rule, epochs run, the best (of ``best_score``, the best
    epoch's, and ``init_val``, the untrained model's) and initial validation losses, the threshold rule's
    scale, whether the untrained model was kept, wall time, the kept model's size and the splits."""
    trainer, threshold = run.trainer, run.threshold
    val_metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val")}
    return {
        "stop": reason,
        "epochs_run": int(trainer.current_epoch),
        "best_val_loss": min(best_score, init_val),
        "initial_val_loss": init_val,
        # the threshold rule's scale and divisor, so a run the guards ended says how near it came
        "threshold": {
            "value": conf.threshold,
            "scale": conf.threshold_scale,
            "reference": threshold.reference,
            "best_scaled": threshold.scaled(min(best_score, init_val)),
        },
        "kept_initial_model": bool(kept_initial),
        "last_val_metrics": val_metrics,
        "wall_time_s": wall,
        "parameters": count_parameters(best.net),
        "train_sequences": [s.name for s in train],
        "val_sequences": [s.name for s in val],
        "train_pairs": int(sum(len(s) for s in train)),
    }


def _write_run_files(
    run_dir: Path, best: LitMotionModel, conf: TrainConfig, extra_meta: dict | None, summary: dict
) -> Path:
    """Write ``model.pt``, ``config.yaml`` and ``summary.json`` into ``run_dir``; returns ``model.pt``'s path."""
    model_path = save_model(run_dir / "model.pt", best.net, {"train_config": asdict(conf), **(extra_meta or {})})
    (run_dir / "config.yaml").write_text(
        yaml.safe_dump({"train": asdict(conf), "net": best.net.cfg.to_dict(), **(extra_meta or {})}, sort_keys=False)
    )
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return model_path


def fit(
    train: list[SequenceTensors],
    val: list[SequenceTensors],
    conf: TrainConfig,
    run_dir: Path,
    extra_meta: dict | None = None,
    progress: bool = True,
) -> TrainResult:
    """Train on ``train``, select and stop on ``val``, write the run folder. Deterministic on CPU."""
    _check_splits(train, val)
    quiet_third_party()
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    L.seed_everything(conf.seed, workers=True, verbose=False)
    t0 = time.perf_counter()

    lit = _untrained_model(train, conf)
    data = SentenceDataModule(train, val, conf.window, conf.stride, conf.batch_size, conf.seed)
    run = _make_trainer(conf, run_dir, progress)
    # the untrained model is the road-plane rule (zero-initialised corrections): it competes with
    # every epoch on validation, so training can never leave a model worse there than its start
    init_val = _validation_loss(lit, data, conf)
    if conf.threshold_scale == "initial":
        run.threshold.reference = init_val
    init_state = {k: v.detach().clone() for k, v in lit.state_dict().items()}
    run.trainer.fit(lit, datamodule=data)
    wall = time.perf_counter() - t0
    reason = stop_reason(run.trainer, run.threshold, run.patience)
    logger.info("training stopped by rule %r at epoch %s", reason["rule"], reason.get("epoch"))

    best, best_score, kept_initial = _keep_best(lit, init_state, init_val, run, run_dir)
    _collect_metrics(run.csv_logger, run_dir)
    summary = _summary(
        run,
        conf,
        reason=reason,
        best=best,
        best_score=best_score,
        init_val=init_val,
        kept_initial=kept_initial,
        wall=wall,
        train=train,
        val=val,
    )
    model_path = _write_run_files(run_dir, best, conf, extra_meta, summary)
    return TrainResult(run_dir, model_path, summary)


@torch.no_grad()
def predict_sequence(net: MotionNet, seq: SequenceTensors, chunk: int = 256) -> np.ndarray:
    """Run statefully over a whole sequence, ``chunk`` pairs at a time. → (P, 6) float64, metres:
    the network's translation (camera heights) times ``seq.heights``."""
    net.eval()
    state, out = None, []
    for start in range(0, len(seq), chunk):
        sl = slice(start, start + chunk)
        motion, state = net(
            torch.from_numpy(seq.tokens[sl])[None],
            torch.from_numpy(seq.mask[sl])[None],
            torch.from_numpy(seq.pairs[sl])[None],
            state,
        )
        out.append(motion[0].double().numpy())
    motion = np.concatenate(out) if out else np.zeros((0, 6))
    motion[:, :3] *= seq.height_scale()
    return motion
