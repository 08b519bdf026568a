"""The check every command runs on a ``model.pt`` before it loads it, so a bad file is one clear line."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

from core.errors import InputError

#: keys every ``model.pt`` written by train-lstm holds
MODEL_KEYS = ("config", "state_dict", "feature_spec")


def check_model_file(path: str | os.PathLike) -> Path:
    """A run folder or ``model.pt`` → the ``model.pt`` path; InputError "not a pairvo model: …"
    for a missing, empty, garbage, truncated or foreign file (imports torch)."""
    path = Path(path)
    source = path / "model.pt" if path.is_dir() else path
    if not source.is_file():
        raise InputError(path, "not a run folder or a model.pt (no model.pt here); run train-lstm first")
    if source.stat().st_size == 0:
        raise InputError(source, "not a pairvo model: the file is empty")
    if not zipfile.is_zipfile(source):
        raise InputError(source, "not a pairvo model: not a PyTorch checkpoint (garbage or truncated)")
    import torch  # only once a model file is checked: not in the CLIs' start-up

    try:
        blob = torch.load(source, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises pickle, zip, EOF and runtime errors for a damaged file
        raise InputError(source, f"not a pairvo model: the checkpoint cannot be read ({type(exc).__name__})") from None
    missing = [k for k in MODEL_KEYS if not isinstance(blob, dict) or k not in blob]
    if missing:
        raise InputError(
            source,
            f"not a pairvo model: a PyTorch file without pairvo's {', '.join(missing)} (train-lstm writes model.pt)",
        )
    return source
