"""Motion models stepped one pair at a time: the torch ``MotionNet.step`` or the exported graph on onnxruntime.

Both carry the LSTM state between calls, so a stream of pairs gives the motions the offline
sequence model gives. :class:`OnnxStepper` needs neither torch nor Lightning.

A model is named by a path (run folder, ``model.pt``, ``.onnx``) or by a shipped model's bare name
(:mod:`pairvo.models.pretrained`: ``open_road``, ``park``, ``night``, ``all``); :func:`resolve_model` turns
either into the file to load.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from pairvo.core.config import closest
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.inputs import Expect, check_input

from .checkpoint import check_model_file, looks_like_onnx
from .onnx_runtime import OnnxMotionModel, OnnxState
from .pretrained import DEFAULT_MODEL, SHIPPED, is_shipped_name, shipped_dir

if TYPE_CHECKING:
    from .net import LSTMState

logger = logging.getLogger("pairvo.infer")


class Backend(str, Enum):
    TORCH = "torch"
    ONNX = "onnx"


class MotionStepper(Protocol):
    """A motion model stepped one pair at a time, carrying its LSTM state."""

    meta: dict[str, Any]

    def step(self, tokens: np.ndarray, mask: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        """(N, Ft) float32, (N,) bool, (Fp,) float32 → (6,) float64 motion; advances the state."""


class TorchStepper:
    """``MotionNet.step`` of a run folder / ``model.pt`` (imports torch)."""

    def __init__(self, path: str | os.PathLike, threads: int | None = 1):
        import torch  # torch and lightning (pairvo.models.train) only for the torch backend

        from .train import load_model

        if threads is not None:
            torch.set_num_threads(int(threads))
        self._torch = torch
        source = check_model_file(path)  # "not a pairvo model: …" for garbage, empty or foreign files
        try:
            self.net, self.meta = load_model(source)
        except Exception as exc:  # noqa: BLE001  (torch raises many kinds for a damaged or foreign checkpoint)
            raise InputError(
                source, f"not a pairvo model: its weights do not load ({type(exc).__name__}: {exc})"
            ) from None
        self.state: LSTMState | None = None

    def step(self, tokens: np.ndarray, mask: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        t = self._torch
        motion, self.state = self.net.step(t.from_numpy(tokens), t.from_numpy(mask), t.from_numpy(pairs), self.state)
        return motion.double().numpy()  # the same cast as pairvo.models.train.predict_sequence


class OnnxStepper:
    """The exported graph on onnxruntime (no torch)."""

    def __init__(self, path: str | os.PathLike, threads: int | None = 1):
        self.model = OnnxMotionModel(path, threads)
        self.meta = self.model.meta
        self.state: OnnxState | None = None

    def step(self, tokens: np.ndarray, mask: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        motion, self.state = self.model.step(tokens, mask, pairs, self.state)
        return motion.astype(np.float64)


def stepper_backend(stepper: MotionStepper) -> Backend:
    """The backend a stepper runs on: onnx for :class:`OnnxStepper`, torch for anything else."""
    return Backend.ONNX if isinstance(stepper, OnnxStepper) else Backend.TORCH


@dataclass(frozen=True)
class ModelChoice:
    """What a model argument names: ``path``, the run folder / ``model.pt`` / ``.onnx`` to load, and
    ``shipped``, the shipped model's name when a bare name picked one (else None)."""

    path: Path
    shipped: str | None = None


def resolve_model(
    model: str | os.PathLike | None, backend: Backend | str | None = None, root: str | os.PathLike | None = None
) -> ModelChoice:
    """A model argument → the file to load. None: the default shipped model (``all``). A bare
    shipped name (a ``str`` in :data:`pairvo.models.pretrained.SHIPPED`) is that shipped model's folder
    under ``root`` (default :func:`pairvo.models.pretrained.pretrained_root`): its ``model.onnx`` for the
    onnx backend, the folder (its ``model.pt``) otherwise; a folder of that name in the working
    directory is ``./NAME``. Anything else is a path, which must exist; InputError naming the
    shipped models (the closest first) when it does not."""
    model = DEFAULT_MODEL if model is None else model
    if isinstance(model, str) and is_shipped_name(model):
        if Path(model).exists():
            logger.warning("--model %s is the shipped model; pass ./%s for the folder of that name here", model, model)
        folder = shipped_dir(model, None if root is None else Path(root))
        onnx = backend is not None and Backend(backend) is Backend.ONNX
        return ModelChoice(folder / "model.onnx" if onnx else folder, model)
    path = Path(model)
    if not os.path.lexists(path):
        bare = os.sep not in str(model) and "/" not in str(model) and not path.suffix
        raise InputError(
            path,
            "model does not exist: expected a train-lstm run folder, a model.pt, a .onnx file or a shipped "
            f"model name{closest(str(model), SHIPPED) if bare else ''}; shipped names: {', '.join(SHIPPED)}",
        )
    return ModelChoice(check_input(path, Expect.FILE_OR_FOLDER, "model"))  # a FIFO, a device, a symlink loop


def load_stepper(
    model: str | os.PathLike, backend: Backend | str | None = None, threads: int | None = 1
) -> MotionStepper:
    """``model``: a run folder, a ``model.pt``, an exported ``.onnx`` or a shipped model's name
    (:func:`resolve_model`); ``backend`` defaults to onnx for ``.onnx`` files and torch otherwise.
    ``threads``: the model's threads (None: leave the process settings)."""
    path = resolve_model(model, backend).path
    is_onnx = path.suffix.lower() == ".onnx" or looks_like_onnx(path)  # an export under another name too
    backend = Backend(backend) if backend is not None else (Backend.ONNX if is_onnx else Backend.TORCH)
    if backend is Backend.ONNX and not is_onnx:
        raise ConfigError(
            f"--backend onnx needs an exported model: run `export-model {path} --out model.onnx` "
            "and pass --model model.onnx"
        )
    if backend is Backend.TORCH and is_onnx:
        raise ConfigError(
            f"{path} is an ONNX export: use --backend onnx (or name it .onnx), "
            "or pass the run folder for --backend torch"
        )
    if backend is Backend.TORCH and path.is_dir() and not (path / "model.pt").is_file():
        raise InputError(path, "not a run folder (no model.pt); run train-lstm first")
    return OnnxStepper(path, threads) if backend is Backend.ONNX else TorchStepper(path, threads)
