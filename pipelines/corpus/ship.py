"""The shipping stage of ``make models``: the chosen seed's trained model of each train scenario →
``models/pretrained/<name>/`` with ``model.pt``, ``model.onnx`` and ``card.json``.

The shipped files hold no path of the machine that built them (the run's feature and runs folders
are dropped from the metadata, the ONNX file names its source ``model.pt``), so the same recipe
and code give the same bytes in any checkout. The card records what the model was trained on,
how its training stopped, and what it measured: every test set of the corpus report for each seed
and their mean ± standard deviation, and each real KITTI clip of the report (``real.clips``) streamed
through vo-infer's path at each of ``ship.real_scales`` (``real_stream``: {"<set>/scale_<s>": figures}).
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

import numpy as np

from pairvo import configs
from pairvo.core.atomic import atomic_dir, atomic_write_text
from pairvo.core.config import fingerprint, to_plain
from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M
from pairvo.features.pair_tables import read_manifest
from pairvo.models.feature_spec import code_version
from pairvo.models.session import VOModel
from pairvo.pipelines.corpus.chain import ChainConfig, ChainResult
from pairvo.pipelines.readers import SequenceReader
from pairvo.pipelines.report.scoring import score
from pairvo.pipelines.training.lstm import train_lstm
from pairvo.pipelines.training.scenario import load_scenario_config

logger = logging.getLogger("pairvo.ship")

#: card.json's format
CARD_FORMAT = "pairvo-model-card/1"
#: the figures a card gives per test set (the report's per-cell means over its sequences)
CARD_METRICS = ("t_err_pct", "r_err_deg_per_100m", "ate_se3_m", "drift_pct", "speed_rmse_mps")


def shipped_run(conf: ChainConfig, result: ChainResult, name: str) -> Path:
    """The run folder of train scenario ``name`` at the shipped seed, as the corpus report trained it
    (reused by its fingerprint, so nothing trains here when the report ran)."""
    assert conf.ship is not None
    rc = result.report_config
    sc = load_scenario_config(name).override(
        features=result.features, runs=rc.runs, train={**dict(rc.lstm or {}), "seed": conf.ship.seed}
    )
    return train_lstm(sc, progress=False)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _portable_meta(meta: dict) -> dict:
    """The model's metadata without the building machine's folders (features, runs)."""
    out = dict(meta)
    if isinstance(out.get("scenario_config"), dict):
        out["scenario_config"] = {k: v for k, v in out["scenario_config"].items() if k not in ("features", "runs")}
    return out


def seed_results(results: dict, method: str, train: str) -> dict[str, dict]:
    """{test set: {"mean": {metric: m}, "std": {metric: s}, "values": {metric: [per seed]}}} of
    ``method`` trained on ``train``, from the report's results.json: its ``seed_spread`` where the
    report ran several seeds, else its cells (one seed; std null)."""
    out: dict[str, dict] = {}
    for cell in (results.get("seed_spread") or {}).get("cells", []):
        if cell["method"] == method and cell["train"] == train:
            metrics = cell.get("metrics") or {}
            out[cell["test"]] = {
                part: {k: (metrics.get(k) or {}).get(field) for k in CARD_METRICS}
                for part, field in (("mean", "mean"), ("std", "std"), ("values", "values"))
            }
    if out:
        return out
    for cell in results.get("cells", []):
        if cell["method"] == method and cell["train"] == train:
            out[cell["test"]] = {
                "mean": {k: cell.get(k) for k in CARD_METRICS},
                "std": dict.fromkeys(CARD_METRICS),
                "values": {k: [cell.get(k)] for k in CARD_METRICS},
            }
    return out


def stream_real_clip(model_dir: Path | VOModel, clip: Path, scale: float, camera_height_m: float) -> dict:
    """The real clip resized by ``scale`` and streamed through vo-infer's path
    (:class:`~pairvo.models.session.VOSession`, onnx backend, one thread; frames resized to the model's
    resolution by its own rule) → the report's figures against the clip's ground truth (drift anchored
    at the first true pose, no alignment). ``model_dir``: a model folder, or a model loaded with
    the backend wanted (a benchmark's variant of its feature config)."""
    from pairvo.models.session import is_unit_scale
    from pairvo.pipelines.readers import open_input
    from pairvo.pipelines.readers.base import ResizedReader

    reader = open_input(f"kitti:{clip}")
    if not is_unit_scale(scale):
        reader = ResizedReader(reader, scale)
    return stream_scored(model_dir, reader, np.asarray(reader.poses, np.float64), camera_height_m)[0]


def stream_scored(
    model_dir: Path | VOModel, reader: SequenceReader, gt: np.ndarray, camera_height_m: float
) -> tuple[dict, np.ndarray]:
    """Any source (a KITTI folder, a video…) streamed as :func:`stream_real_clip` streams a clip
    and scored against its true camera-to-world poses ``gt`` (N, 4, 4), one per frame → (the same
    figures, the estimated poses (N, 4, 4) anchored at ``gt[0]``)."""
    from pairvo.pipelines.common.streaming import frames, open_stream

    size = (reader.intrinsics.width, reader.intrinsics.height)
    model = model_dir if isinstance(model_dir, VOModel) else model_dir / "model.onnx"
    stream = open_stream(model, reader, "onnx", threads=1, camera_height_m=camera_height_m)
    for _ in stream.session.run(frames(stream.reader)):
        pass
    res = stream.session.close()
    reader = stream.reader
    est = gt[0] @ res.poses  # anchored at the first true pose
    scored = score(gt, est, res.timestamps)
    return {
        "input_size": list(size),
        "model_input_size": [reader.intrinsics.width, reader.intrinsics.height],
        "camera_height_m": camera_height_m,
        **{k: scored.get(k) for k in ("drift_pct", "ate_se3_m", "speed_rmse_mps", "path_length_m")},
        "status": res.status,
    }, est


def real_streams(
    model_dir: Path, clips: dict[str, Path], scales: tuple[float, ...], camera_height_m: float, name: str
) -> dict[str, dict]:
    """:func:`stream_real_clip` of every real clip (``real.clips``: {set: folder}; one not there is
    left out) at every scale → the card's ``real_stream``: {"<set>/scale_<s>": figures}."""
    real = {}
    for set_name, clip in clips.items():
        if not Path(clip).is_dir():
            continue
        for s in scales:
            key = f"{set_name}/scale_{s:g}"
            real[key] = stream_real_clip(model_dir, Path(clip), s, camera_height_m)
            logger.info("%s on the real clip %s: drift %.2f %%", name, key, real[key]["drift_pct"])
    return real


def model_card(name: str, conf: ChainConfig, result: ChainResult, run_dir: Path, meta: dict, real: dict) -> dict:
    """card.json of shipped model ``name`` (see the module docstring)."""
    assert conf.ship is not None
    summary = json.loads((run_dir / "summary.json").read_text())
    results = json.loads((result.report.parent / "results.json").read_text())
    manifest = read_manifest(result.features) or {}
    spec = meta.get("feature_spec") or {}
    camera = spec.get("camera") or {}
    rc = result.report_config
    return {
        "format": CARD_FORMAT,
        "name": name,
        "description": f"pairvo's LSTM over FLANN_PSC-RANSAC sentences, trained on the {name} corpus "
        f"({', '.join(meta.get('train_scenarios') or [name])}) by `make models`",
        "files": {},  # filled by ship_models with each file's size and SHA-256
        "parameters": summary.get("parameters"),
        "seed": conf.ship.seed,
        "preset": (meta.get("feature_config") or {}).get("name"),
        "tokens_per_pair": spec.get("tokens_per_pair"),
        "training_camera": camera,
        "training_resolution": [camera.get("width"), camera.get("height")],
        "training_data": {
            "features_fingerprint": meta.get("features_fingerprint"),
            "feature_code_version": manifest.get("code_version"),
            "train_sequences": summary.get("train_sequences"),
            "val_sequences": summary.get("val_sequences"),
            "train_pairs": summary.get("train_pairs"),
            "corpus_recipe": "configs/corpus.yaml",
            "corpus_fingerprint": fingerprint(to_plain(conf), digits=12),
        },
        "code_version": code_version(),
        "run_fingerprint": meta.get("run_fingerprint"),
        "train_config": _portable_meta(meta).get("scenario_config", {}).get("train"),
        "stop": summary.get("stop"),
        "epochs_run": summary.get("epochs_run"),
        "initial_val_loss": summary.get("initial_val_loss"),
        "best_val_loss": summary.get("best_val_loss"),
        "kept_initial_model": summary.get("kept_initial_model"),
        "wall_time_s": summary.get("wall_time_s"),
        "results": {
            "seeds": list(getattr(rc, "seeds", (conf.ship.seed,))),
            "test_sets": seed_results(results, "pairvo_lstm", name),
            "real_stream": real,
            "data": {t: v.get("data") for t, v in (results.get("test_sets") or {}).items()},
        },
        "make_models_stage_s": dict(result.timings),
    }


def ship_root(conf: ChainConfig, root: Path | None = None) -> Path:
    """Where the shipped folders go: ``root``, else ``ship.to`` (relative: to the checkout)."""
    assert conf.ship is not None, "the config has no ship: section"
    to = conf.ship.to
    return Path(root) if root is not None else (to if to.is_absolute() else configs.checkout_root() / to)


def ship_models(conf: ChainConfig, result: ChainResult, root: Path | None = None) -> list[Path]:
    """Write ``<root>/<name>/`` for each ``ship.names`` (root: ``ship.to`` from the checkout); → the folders."""
    from pairvo.models.export import export_onnx
    from pairvo.models.train import load_model, save_model  # torch only when shipping

    assert conf.ship is not None, "the config has no ship: section"
    ship = conf.ship
    root = ship_root(conf, root)
    rc = result.report_config
    clips = dict(rc.real.clips or {}) if rc.real is not None else {}
    height = rc.real.camera_height_m if rc.real is not None else DEFAULT_CAMERA_HEIGHT_M
    folders = []
    for name in ship.names:
        run_dir = shipped_run(conf, result, name)
        net, meta = load_model(run_dir)
        with atomic_dir(root / name) as tmp:
            save_model(tmp / "model.pt", net, _portable_meta(meta))
            export_onnx(tmp / "model.pt", tmp / "model.onnx", source_name="model.pt")
            real = real_streams(tmp, clips, ship.real_scales, height, name)
            card = model_card(name, conf, result, run_dir, meta, real)
            card["files"] = {
                f: {"bytes": (tmp / f).stat().st_size, "sha256": _sha256(tmp / f)} for f in ("model.pt", "model.onnx")
            }
            atomic_write_text(tmp / "card.json", json.dumps(card, indent=2, sort_keys=False, default=str) + "\n")
        folders.append(root / name)
        logger.info("shipped %s (seed %d, run %s) → %s", name, ship.seed, run_dir.name, root / name)
    return folders
