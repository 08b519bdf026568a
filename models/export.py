"""Export a trained :class:`~pairvo.models.net.MotionNet` to ONNX for torch-free inference.

The graph is the plain module's ``forward`` with the LSTM state as explicit inputs and outputs
(see :mod:`pairvo.models.onnx_runtime` for the signature); the normalisation buffers are constants in
it. pairvo's metadata (feature spec, the extraction preset, the net config, the source model's
hash) goes into the file's ``metadata_props``, so one ``.onnx`` file is a whole deployment.
Every export is checked against torch on random inputs before it is put in place.
"""

from __future__ import annotations

import json
import logging
import os
import warnings
from importlib import metadata as im
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from pairvo.core.atomic import atomic_file
from pairvo.core.config import source_digest
from pairvo.core.errors import InputError

from .net import MotionNet
from .onnx_runtime import INPUT_NAMES, METADATA_KEY, OUTPUT_NAMES, OnnxMotionModel

logger = logging.getLogger("pairvo.export")

#: the largest |torch − onnxruntime| an export may show on its check inputs
TOLERANCE = 1e-5
OPSET = 17


class _StatefulGraph(nn.Module):
    """``MotionNet.forward`` with the state as plain tensors (ONNX has no tuples of inputs)."""

    def __init__(self, net: MotionNet):
        super().__init__()
        self.net = net

    def forward(self, tokens, mask, pairs, h, c):
        motion, (h_out, c_out) = self.net(tokens, mask, pairs, (h, c))
        return motion, h_out, c_out


def _sha256(path: Path) -> str:
    """The file's SHA-256 (hex): what says which ``model.pt`` an export was made from."""
    return source_digest([path])


def example_inputs(
    net: MotionNet, tokens_per_pair: int, batch: int = 1, length: int = 1, seed: int = 0
) -> dict[str, np.ndarray]:
    """Random inputs at the scale of the training data (its normalisation statistics).

    tokens (B, L, N, Ft), mask (B, L, N) with some padding, pairs (B, L, Fp), h and c
    (layers, B, H) small random values. Deterministic in ``seed``.
    """
    rng = np.random.default_rng(seed)
    cfg = net.cfg
    tm, ts = net.token_mean.numpy(), net.token_std.numpy()
    pm, ps = net.pair_mean.numpy(), net.pair_std.numpy()
    tokens = (tm + ts * rng.standard_normal((batch, length, tokens_per_pair, cfg.token_dim))).astype(np.float32)
    mask = rng.random((batch, length, tokens_per_pair)) < 0.8
    pairs = (pm + ps * rng.standard_normal((batch, length, cfg.pair_dim))).astype(np.float32)
    shape = (cfg.lstm_layers, batch, cfg.lstm_hidden)
    h = (0.1 * rng.standard_normal(shape)).astype(np.float32)
    c = (0.1 * rng.standard_normal(shape)).astype(np.float32)
    return {"tokens": tokens, "mask": mask, "pairs": pairs, "h": h, "c": c}


def max_difference(net: MotionNet, session: OnnxMotionModel, inputs: dict[str, np.ndarray]) -> float:
    """Largest |torch − onnxruntime| over motion and the new state for ``inputs``."""
    with torch.no_grad():
        t = {k: torch.from_numpy(v) for k, v in inputs.items()}
        ref = _StatefulGraph(net).eval()(t["tokens"], t["mask"], t["pairs"], t["h"], t["c"])
    motion, (h, c) = session.forward(inputs["tokens"], inputs["mask"], inputs["pairs"], (inputs["h"], inputs["c"]))
    return float(max(np.abs(r.numpy() - o).max() for r, o in zip(ref, (motion, h, c))))


def export_metadata(
    meta: dict[str, Any], net: MotionNet, source: Path, source_name: str | None = None
) -> dict[str, Any]:
    """The JSON stored in the ONNX file: what vo-infer needs to rebuild features and state.
    ``source_name`` is recorded as the source instead of ``source``'s path (a shipped model names
    its own file, so the bytes do not depend on the folder it was built in)."""
    try:
        version = im.version("pairvo")
    except im.PackageNotFoundError:
        version = "0+unknown"
    return {
        "format": "pairvo-motionnet-onnx/1",
        "pairvo_version": version,
        "source_model": str(source) if source_name is None else source_name,
        "source_sha256": _sha256(source),
        "net_config": net.cfg.to_dict(),
        "feature_spec": meta["feature_spec"],
        "features_fingerprint": meta.get("features_fingerprint"),
        "feature_config": meta.get("feature_config"),
        "scenario": meta.get("scenario"),
        "train_scenarios": meta.get("train_scenarios"),
        "run_fingerprint": meta.get("run_fingerprint"),
        "opset": OPSET,
        "inputs": list(INPUT_NAMES),
        "outputs": list(OUTPUT_NAMES),
    }


def export_onnx(
    run_dir: str | os.PathLike,
    out: str | os.PathLike,
    overwrite: bool = False,
    tolerance: float = TOLERANCE,
    source_name: str | None = None,
) -> Path:
    """Export the model of ``run_dir`` (a run folder or its ``model.pt``) to ``out``; returns ``out``.

    Batch and sequence length stay dynamic; the token budget N is the model's. An existing
    ``out`` exported from the same ``model.pt`` (same SHA-256) is kept unless ``overwrite``.
    Raises InputError when onnxruntime's outputs differ from torch's by more than ``tolerance``.
    ``source_name``: recorded as the source model instead of its path (see :func:`export_metadata`).
    """
    from .train import load_model  # lightning (pairvo.models.train) only once there is a model to export

    run_dir, out = Path(run_dir), Path(out)
    source = run_dir / "model.pt" if run_dir.is_dir() else run_dir
    if not source.is_file():
        raise InputError(run_dir, "not a run folder or model.pt (no model.pt); run train-lstm first")
    if out.is_dir():
        raise InputError(out, "is a folder: the output is a .onnx file path")
    if out.exists() and not overwrite:
        try:
            existing = OnnxMotionModel(out).meta
        except InputError:  # someone's file, not an export: never replaced without overwrite
            raise InputError(out, "exists and is not a pairvo export; use --overwrite to replace it") from None
        if existing.get("source_sha256") == _sha256(source):
            logger.info(
                "%s is already the export of %s: kept (export-model --overwrite redoes it; overwrite=True in Python)",
                out,
                source,
            )
            return out
        logger.info("%s is the export of another model (%s): replacing it", out, existing.get("source_model"))
    net, meta = load_model(source)
    if "feature_spec" not in meta:
        raise InputError(source, "model.pt has no feature_spec metadata; retrain with train-lstm")
    n_tokens = int(meta["feature_spec"]["tokens_per_pair"])
    graph = _StatefulGraph(net).eval()
    example = {k: torch.from_numpy(v) for k, v in example_inputs(net, n_tokens).items()}
    dynamic = {
        "tokens": {0: "batch", 1: "pairs"},
        "mask": {0: "batch", 1: "pairs"},
        "pairs": {0: "batch", 1: "pairs"},
        "h": {1: "batch"},
        "c": {1: "batch"},
        "motion": {0: "batch", 1: "pairs"},
        "h_out": {1: "batch"},
        "c_out": {1: "batch"},
    }
    try:
        with atomic_file(out) as tmp:  # renamed onto ``out`` only once the export passed its check
            _export_checked(graph, example, dynamic, net, meta, source, tmp, out, n_tokens, tolerance, source_name)
    except OSError as exc:  # the folder, or the final rename: named as the file asked for
        raise _naming(exc, None, out) from None
    return out


def _export_checked(
    graph: nn.Module,
    example: dict,
    dynamic: dict,
    net: MotionNet,
    meta: dict[str, Any],
    source: Path,
    tmp: Path,
    out: Path,
    n_tokens: int,
    tolerance: float,
    source_name: str | None = None,
) -> None:
    """Export ``graph`` into ``tmp``, add pairvo's metadata and check it against torch; errors name ``out``."""
    import onnx  # only when an export is written

    try:
        open(tmp, "xb").close()  # fail now, before the export's work, where the folder is not writable
        with torch.no_grad(), warnings.catch_warnings():
            # the state *is* an input, which is what this warning asks for
            warnings.filterwarnings("ignore", message="Exporting a model to ONNX with a batch_size other than 1")
            # the legacy exporter is chosen on purpose (dynamo=False); its deprecation and tracer notes are noise
            warnings.filterwarnings("ignore", category=DeprecationWarning)
            warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
            # the legacy (TorchScript) exporter: exports nn.LSTM with explicit state as one ONNX LSTM op
            torch.onnx.export(
                graph,
                tuple(example[k] for k in INPUT_NAMES),
                str(tmp),
                input_names=list(INPUT_NAMES),
                output_names=list(OUTPUT_NAMES),
                dynamic_axes=dynamic,
                opset_version=OPSET,
                do_constant_folding=True,
                dynamo=False,
            )
        model = onnx.load(str(tmp))
        onnx.checker.check_model(model)
        info = export_metadata(meta, net, source, source_name)
        entry = model.metadata_props.add()
        entry.key, entry.value = METADATA_KEY, json.dumps(info, sort_keys=True, default=str)
        model.producer_name = "pairvo"
        onnx.save(model, str(tmp))
        session = OnnxMotionModel(tmp)
        # one pair (the streaming shape) and a window of several (the offline shape)
        diff = max(
            max_difference(net, session, example_inputs(net, n_tokens, 1, 1, seed=1)),
            max_difference(net, session, example_inputs(net, n_tokens, 2, 5, seed=2)),
        )
        if not diff <= tolerance:
            raise InputError(out, f"onnxruntime differs from torch by {diff:.3g} > {tolerance:g}; export refused")
        logger.info("exported %s → %s (max |torch − onnxruntime| = %.2g)", source, out, diff)
    except InputError as exc:  # errors name the file asked for, not the temporary one
        if exc.path == str(tmp):
            raise InputError(out, exc.what, exc.line) from None
        raise
    except OSError as exc:
        raise _naming(exc, tmp, out) from None


def _naming(exc: OSError, tmp: Path | None, out: Path) -> OSError:
    """``exc`` with the temporary file (or, for ``tmp=None``, any file in ``out``'s folder) named ``out``."""

    def rename(name):
        if name is None:
            return None
        if (tmp is not None and str(name) == str(tmp)) or (tmp is None and Path(name).parent == out.parent):
            return str(out)
        return name

    return (
        type(exc)(exc.errno, exc.strerror, rename(exc.filename), None, rename(exc.filename2))
        if exc.errno is not None
        else exc
    )
