"""The check every command runs on a ``model.pt`` before it loads it, so a bad file is one clear line."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

from pairvo.core.errors import InputError
from pairvo.core.inputs import Expect, check_input

#: keys every ``model.pt`` written by train-lstm holds
MODEL_KEYS = ("config", "state_dict", "feature_spec")

#: how an ONNX file (a protobuf ``ModelProto``) starts: field 1 (``ir_version``, a varint) …
_ONNX_FIRST_TAG = 0x08
#: … followed by another ModelProto field: 2-8 length-delimited (producer, domain, graph, opsets …)
_ONNX_NEXT_TAGS = frozenset({0x12, 0x1A, 0x22, 0x2A, 0x32, 0x3A, 0x42})
#: the ONNX IR versions there are (1 in 2017 … 10 in 2024), with room for the next few
_ONNX_IR_VERSIONS = range(1, 32)


def looks_like_onnx(path: str | os.PathLike) -> bool:
    """True when ``path`` is a regular file whose first bytes are an ONNX model's (whatever its
    name): ``ir_version`` as the first field, then another ModelProto field. Reads 3 bytes."""
    try:
        if not Path(path).is_file():
            return False
        with open(path, "rb") as fh:
            head = fh.read(3)
    except OSError:
        return False
    return len(head) == 3 and head[0] == _ONNX_FIRST_TAG and head[1] in _ONNX_IR_VERSIONS and head[2] in _ONNX_NEXT_TAGS


def check_model_file(path: str | os.PathLike) -> Path:
    """A run folder or ``model.pt`` → the ``model.pt`` path; InputError "not a pairvo model: …"
    for a missing, empty, garbage, truncated or foreign file, and one saying so for an ONNX
    export under another name (imports torch)."""
    path = Path(path)
    source = path / "model.pt" if path.is_dir() else path
    if not os.path.lexists(source):
        raise InputError(path, "not a run folder or a model.pt (no model.pt here); run train-lstm first")
    check_input(source, Expect.FILE, "model")  # a FIFO (opening it would block), a device, a symlink loop
    if source.stat().st_size == 0:
        raise InputError(source, "not a pairvo model: the file is empty")
    if looks_like_onnx(source):
        raise InputError(
            source,
            "this is an ONNX export, not a PyTorch checkpoint: run it with --backend onnx "
            "(or name it .onnx), or pass the train-lstm run folder",
        )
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
