"""The models pairvo ships: ``models/pretrained/<name>/`` with ``model.pt``, ``model.onnx`` and
``card.json`` (what it was trained on, how it stopped, what it measured), written by ``make models``
(:mod:`pairvo.pipelines.build_models`) and installed as package data, so ``vo-infer --model open_road``
works from any folder straight after ``make setup``.

``$PAIRVO_PRETRAINED``, when set, is the folder searched instead of this package's (a folder of
``<name>/`` model folders: tests, or models built elsewhere); a ``root`` argument overrides both.

No torch here: resolving a name is a path lookup.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from pairvo.core.config import closest
from pairvo.core.errors import InputError
from pairvo.core.scenarios import TRAIN_SCENARIOS

#: where the shipped models live (this package's folder)
PRETRAINED_DIR = Path(__file__).resolve().parent
#: the environment variable naming another folder of shipped models (read on every lookup)
PRETRAINED_ENV = "PAIRVO_PRETRAINED"
#: the names ``make models`` ships: one model per train scenario
SHIPPED = tuple(TRAIN_SCENARIOS)
#: the model ``vo-infer`` uses when no ``--model`` is given
DEFAULT_MODEL = "all"
#: the files of one shipped model
MODEL_FILES = ("model.pt", "model.onnx", "card.json")


def pretrained_root(root: str | os.PathLike | None = None) -> Path:
    """The folder holding the shipped models: ``root`` when given, else ``$PAIRVO_PRETRAINED`` when
    set, else :data:`PRETRAINED_DIR` (this package's folder, installed with the package data)."""
    if root is not None:
        return Path(root)
    env = os.environ.get(PRETRAINED_ENV)
    return Path(env).expanduser() if env else PRETRAINED_DIR


def shipped_names(root: Path | None = None) -> list[str]:
    """The shipped models present under ``root`` (default: :func:`pretrained_root`), in :data:`SHIPPED` order."""
    root = pretrained_root(root)
    return [n for n in SHIPPED if (root / n / "model.pt").is_file() and (root / n / "model.onnx").is_file()]


def is_shipped_name(text: str) -> bool:
    """``text`` names a shipped model (a bare name, not a path)."""
    return text in SHIPPED


def shipped_dir(name: str, root: Path | None = None) -> Path:
    """The folder of shipped model ``name`` under ``root`` (default: :func:`pretrained_root`);
    InputError naming the shipped ones when it is not there."""
    from_env = root is None and bool(os.environ.get(PRETRAINED_ENV))
    root = pretrained_root(root)
    if name not in SHIPPED:
        raise InputError(
            None, f"no shipped model {name!r}{closest(name, SHIPPED)}; shipped names: {', '.join(SHIPPED)}"
        )
    if from_env and not root.is_dir():
        raise InputError(
            root,
            f"${PRETRAINED_ENV} names this folder of shipped models, which "
            f"{'is not a folder' if os.path.lexists(root) else 'does not exist'}: "
            f"fix or unset {PRETRAINED_ENV} (unset, the models installed with pairvo are used; "
            "`make models` builds them)",
        )
    folder = root / name
    missing = [f for f in MODEL_FILES if not (folder / f).is_file()]
    if missing:
        raise InputError(
            folder,
            f"shipped model {name!r} lacks {', '.join(missing)}"
            + (f" (this folder is under ${PRETRAINED_ENV})" if from_env else "")
            + ": run `make models` to build the shipped models",
        )
    return folder


def read_card(name: str, root: Path | None = None) -> dict:
    """The model card (``card.json``) of shipped model ``name``."""
    path = shipped_dir(name, root) / "card.json"
    try:
        return json.loads(path.read_text())
    except ValueError as exc:
        raise InputError(path, f"not a JSON model card: {exc}") from None
