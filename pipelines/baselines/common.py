"""What the baselines share: the sequence they read, the essential-matrix prior of the
Parquet ``pairs`` table, the constant-velocity carry of flagged pairs, frame access, saving, and
the cost of a network (:func:`count_macs`, :func:`count_trainable`, :func:`motion_net_macs_per_pair`).

Motion convention everywhere: a pair's relative motion is ``T_t⁻¹ T_{t+1}`` in camera-t axes,
as 6-DoF ``[tx, ty, tz, rx, ry, rz]`` (the order of :data:`pairvo.models.feature_spec.TARGET`).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np

from pairvo.core.config import build, to_plain
from pairvo.core.config import fingerprint as config_fingerprint
from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M
from pairvo.core.errors import ConfigError, FrameReadError, InputError
from pairvo.features.pair_tables import read_manifest
from pairvo.models.data import load_split
from pairvo.models.feature_spec import PAIR_FEATURES
from pairvo.models.windows import SequenceTensors

from ..readers import CameraIntrinsics, open_sequence

logger = logging.getLogger("pairvo.baselines")

T = TypeVar("T")

_I = {name: i for i, name in enumerate(PAIR_FEATURES)}
#: forward along the optical axis: the direction of a flagged first pair (nothing to carry yet)
FORWARD = np.array([0.0, 0.0, 1.0])


@dataclass
class BaselineSequence:
    """One sequence as the baselines see it: the Parquet tensors plus where its frames are.

    ``tensors``: from :func:`pairvo.models.data.load_split` (P pairs, ``target`` (P, 6), ``timestamps`` (P+1,)).
    ``source``: the ``kind:PATH`` spec of its frames (the feature manifest's ``source``).
    ``intrinsics``: of the frames as the reader decodes them (manifest), or None (then the reader's).
    The road-plane cue (``road_step``, ``log_n_road``) is among the tensors' pair columns and
    the camera heights are ``tensors.heights``.
    """

    tensors: SequenceTensors
    source: str
    intrinsics: CameraIntrinsics | None = None

    @property
    def name(self) -> str:
        return self.tensors.name

    def __len__(self) -> int:
        return len(self.tensors)


def load_baseline_sequences(
    features_dir: str | os.PathLike,
    scenarios: list[str],
    split: str,
    tokens_per_pair: int = 1,
    camera_height_m: float | None = None,
) -> list[BaselineSequence]:
    """Every sequence of ``split`` in ``scenarios`` of a feature dataset, with its frame source.

    The baselines use only the pair columns; ``tokens_per_pair`` is kept small to save memory.
    ``camera_height_m`` (m) is the height for pairs without their own ``camera_height_m`` (real footage).
    """
    features_dir = Path(features_dir)
    seqs = load_split(
        features_dir,
        scenarios,
        split,
        tokens_per_pair,
        DEFAULT_CAMERA_HEIGHT_M if camera_height_m is None else camera_height_m,
    )
    manifest = read_manifest(features_dir) or {}
    entries = {f"{e['scenario']}/{e['sequence']}": e for e in manifest.get("sequences", [])}
    out = []
    for s in seqs:
        entry = entries.get(s.name)
        if entry is None or not entry.get("source"):
            raise InputError(features_dir / "_manifest.json", f"no frame source recorded for sequence {s.name}")
        intr = entry.get("intrinsics")
        out.append(BaselineSequence(s, str(entry["source"]), CameraIntrinsics(**intr) if intr else None))
    return out


# --------------------------------------------------------------------------- the Parquet prior


def pair_column(seq: SequenceTensors, name: str) -> np.ndarray:
    """One column of :data:`pairvo.models.feature_spec.PAIR_FEATURES` → (P,) float64."""
    return seq.pairs[:, _I[name]].astype(np.float64)


def geometry_prior(seq: SequenceTensors) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stored essential-matrix motion: rotation vectors (P, 3), unit directions (P, 3), and
    ``ok`` (P,) bool — status ``ok`` with a finite rotation and direction (zeros elsewhere)."""
    rot = seq.pairs[:, 0:3].astype(np.float64)
    direction = seq.pairs[:, 3:6].astype(np.float64)
    ok = (
        (pair_column(seq, "status_ok") > 0.5)
        & (pair_column(seq, "rot_valid") > 0.5)
        & (pair_column(seq, "dir_valid") > 0.5)
    )
    norm = np.linalg.norm(direction, axis=1, keepdims=True)
    direction = np.where(norm > 0, direction / np.maximum(norm, 1e-12), 0.0)  # float32 → unit again
    return rot, direction, ok


def carry_forward(rot: np.ndarray, direction: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Constant velocity for flagged pairs: a pair that is not ``ok`` takes the rotation and
    direction of the last ``ok`` pair before it (identity / straight ahead before the first).
    (P, 3), (P, 3), (P,) → (P, 3), (P, 3)."""
    rot, direction = rot.copy(), direction.copy()
    last_r, last_t = np.zeros(3), FORWARD.copy()
    for i in range(len(ok)):
        if ok[i]:
            last_r, last_t = rot[i], direction[i]
        else:
            rot[i], direction[i] = last_r, last_t
    return rot, direction


def compose_motion(rot: np.ndarray, direction: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Relative motions ``[step · direction, rot]``. (P, 3), (P, 3), (P,) → (P, 6) float64."""
    return np.concatenate([direction * step[:, None], rot], axis=1)


def pair_dt(seq: SequenceTensors) -> np.ndarray:
    """(P,) seconds between the two frames of each pair."""
    return pair_column(seq, "dt")


def gt_step_lengths(seq: SequenceTensors) -> np.ndarray:
    """(P,) ground-truth translation length of each pair, metres."""
    if seq.target is None:
        raise InputError(None, f"sequence {seq.name} has no ground truth")
    return np.linalg.norm(seq.target[:, :3].astype(np.float64), axis=1)


def gt_speeds(seq: SequenceTensors) -> np.ndarray:
    """(P,) ground-truth speed of each pair (step length / dt), m/s."""
    dt = pair_dt(seq)
    return gt_step_lengths(seq) / np.where(dt > 0, dt, np.nan)


def rolling_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing (causal) rolling mean with partial windows at the start. (P,) → (P,)."""
    if window < 1:
        raise ConfigError(f"smoothing window must be >= 1, got {window}")
    c = np.concatenate([[0.0], np.cumsum(np.asarray(x, np.float64))])
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


# --------------------------------------------------------------------------- frames


def frame_indices(reader, seq: SequenceTensors, tol: float = 1e-3) -> np.ndarray:
    """Reader frame index of each of the sequence's P+1 timestamps (pairs may skip frames)."""
    stamps = np.asarray(reader.timestamps, np.float64)
    want = seq.timestamps if seq.timestamps is not None else stamps[: len(seq) + 1]
    idx = np.clip(np.searchsorted(stamps, want), 0, len(stamps) - 1)
    prev = np.clip(idx - 1, 0, len(stamps) - 1)
    idx = np.where(np.abs(stamps[prev] - want) < np.abs(stamps[idx] - want), prev, idx)
    bad = np.abs(stamps[idx] - want) > tol
    if bad.any():
        k = int(np.nonzero(bad)[0][0])
        raise InputError(reader.root, f"{seq.name}: no frame at t={want[k]:.6f} s (the features' timestamp)")
    return idx


def iter_frames(bseq: BaselineSequence, size: tuple[int, int] | None = None) -> Iterator[np.ndarray | None]:
    """The P+1 frames of a sequence in order, each decoded once: (H, W) uint8, or (h, w) uint8
    resized with INTER_AREA when ``size=(w, h)``; None for a frame that cannot be decoded."""
    reader = open_sequence(bseq.source)
    for i in frame_indices(reader, bseq.tensors):
        try:
            img = reader.read_image(int(i))
        except FrameReadError as exc:
            logger.warning("%s: %s", bseq.name, exc)
            yield None
            continue
        yield img if size is None else cv2.resize(img, size, interpolation=cv2.INTER_AREA)


def sequence_intrinsics(bseq: BaselineSequence) -> CameraIntrinsics:
    return bseq.intrinsics if bseq.intrinsics is not None else open_sequence(bseq.source).intrinsics


# --------------------------------------------------------------------------- configs and saving


def options_config(cls: type[T], options: Mapping[str, Any] | None, what: str | None = None) -> T:
    """A baseline's config dataclass from its options, built by :func:`pairvo.core.config.build` (each
    option checked against its type and range; an unknown option names the closest valid one, and
    the file and line for options read from YAML). ``what``: the baseline's name in messages."""
    return build(cls, options, what=what, noun="option")  # a baseline's settings are its options


def plain(obj: Any) -> Any:
    """Dataclasses / enums / tuples → JSON-able builtins (:func:`pairvo.core.config.to_plain`), except that a
    config may name fields that do not apply to it (``plain_omit``): they are left out of what is
    saved and fingerprinted, so adding an option keeps the older configs' form."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        skip = obj.plain_omit() if hasattr(obj, "plain_omit") else ()
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.name not in skip}
    if isinstance(obj, Mapping):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    return to_plain(obj)


def fingerprint(name: str, config: Any, **extra: Any) -> str:
    """16 hex digits over a baseline's name, config and ``extra`` (e.g. training sequences)."""
    return config_fingerprint({"name": name, "config": plain(config), **plain(extra)}, digits=16)


def write_json(path: Path, obj: Any) -> Path:
    path.write_text(json.dumps(plain(obj), indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return path


def read_json(path: Path, what: str) -> dict:
    if not path.is_file():
        raise InputError(path, f"missing {what}; not a saved baseline folder")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(path, f"not valid JSON ({exc.msg})", line=exc.lineno) from None


def check_saved(meta: dict, name: str, path: Path) -> None:
    if meta.get("name") != name:
        raise InputError(path, f"holds baseline {meta.get('name')!r}, expected {name!r}")


# --------------------------------------------------------------------------- cost

_GATES = {"LSTM": 4, "GRU": 3, "RNN": 1}


def count_trainable(module) -> int:
    """Trainable parameters of a ``torch.nn.Module``."""
    return int(sum(p.numel() for p in module.parameters() if p.requires_grad))


def _conv_macs(m, inputs, out) -> int:
    return int(out.numel() * (m.in_channels // m.groups) * math.prod(m.kernel_size))


def _linear_macs(m, inputs, out) -> int:
    return int(out.numel() * m.in_features)


def _rnn_macs(m, inputs, out) -> int:
    import torch  # torch only when a network is counted

    x = inputs[0]
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"count_macs: {type(m).__name__} on a {type(x).__name__}, expected a padded tensor")
    if x.dim() == 2:  # unbatched (L, F)
        steps = x.shape[0]
    else:
        steps = x.shape[0] * x.shape[1]  # B·L, whichever of them is first
    if getattr(m, "proj_size", 0):
        raise ValueError("count_macs: LSTM with proj_size is not counted")
    gates, dirs, h = _GATES[m.mode.split("_")[0]], 2 if m.bidirectional else 1, m.hidden_size
    total = 0
    for layer in range(m.num_layers):
        n_in = m.input_size if layer == 0 else h * dirs
        total += dirs * steps * gates * h * (n_in + h)  # input and recurrent matrix products per step
    return int(total)


def count_macs(module, *inputs, per_layer: bool = False, **kwargs):
    """Multiply-accumulates of one forward pass of ``module`` on ``inputs``, counted analytically
    from the layer shapes by forward hooks on every ``Conv1d/2d/3d`` (outputs × in-channels/groups
    × kernel), ``Linear`` (outputs × in-features) and ``LSTM``/``GRU``/``RNN`` (per step, layer and
    direction: gates × hidden × (inputs + hidden)). Biases, normalisation, activations, pooling and
    other element-wise work are not MACs and are not counted (eval-mode BatchNorm folds into the conv).

    ``inputs`` are example tensors, or shapes (tuples of ints: zeros of that shape, float32);
    ``kwargs`` go to ``forward``. The module runs once in eval mode without gradients, and its
    train/eval mode is restored. → total MACs (int), or ``{layer name: MACs}`` with ``per_layer``.
    For a per-pair figure run one pair (batch 1, sequence length 1), or divide by the pairs run.
    """
    import torch  # torch only when a network is counted
    from torch import nn

    kinds = (
        ((nn.Conv1d, nn.Conv2d, nn.Conv3d), _conv_macs),
        ((nn.Linear,), _linear_macs),
        ((nn.LSTM, nn.GRU, nn.RNN), _rnn_macs),
    )
    counts: dict[str, int] = {}
    hooks = []
    for name, m in module.named_modules():
        for types, fn in kinds:
            if isinstance(m, types):

                def hook(mod, inp, out, name=name, fn=fn):
                    y = out[0] if isinstance(out, tuple) else out
                    counts[name] = counts.get(name, 0) + fn(mod, inp, y)

                hooks.append(m.register_forward_hook(hook))
                break
    args = [torch.zeros(*x) if isinstance(x, (tuple, list)) else x for x in inputs]
    was_training = module.training
    try:
        module.eval()
        with torch.no_grad():
            module(*args, **kwargs)
    finally:
        for h in hooks:
            h.remove()
        module.train(was_training)
    return counts if per_layer else int(sum(counts.values()))


def motion_net_macs_per_pair(net, tokens_per_pair: int) -> int:
    """MACs of pairvo's ``pairvo.models.net.MotionNet`` for one pair of ``tokens_per_pair`` match tokens
    (all valid: the token MLP runs on every slot, padded or not), via :func:`count_macs`."""
    import torch  # torch only when a network is counted

    cfg = net.cfg
    tokens = torch.zeros(1, 1, int(tokens_per_pair), cfg.token_dim)
    mask = torch.ones(1, 1, int(tokens_per_pair), dtype=torch.bool)
    return count_macs(net, tokens, mask, torch.zeros(1, 1, cfg.pair_dim))
