"""pairvo's configs as package data, and the one YAML loader.

``configs/<kind>/<name>.yaml`` (kinds: ``extract``, ``scenarios``, ``synth``) and the top-level
``report.yaml``, ``demo.yaml``, ``baselines.yaml`` travel inside the installed package and are read
through :mod:`importlib.resources`, so pairvo finds its presets from any folder. A folder named by
``$PAIRVO_CONFIGS`` (same layout) is searched first: a user's own presets override the shipped ones.
Every command also takes a path to a YAML file where it takes a preset name.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from pairvo.core.config import Located, closest
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.inputs import Expect, check_input

#: the environment variable naming a folder of configs searched before the packaged ones
OVERRIDE_ENV = "PAIRVO_CONFIGS"


def _roots() -> list[Path]:
    """The folders searched for configs: ``$PAIRVO_CONFIGS`` (when set) first, then the packaged ones.

    A set variable that names no folder is refused: ignoring it would silently use the shipped
    presets where the user meant their own."""
    roots = []
    override = os.environ.get(OVERRIDE_ENV)
    if override:
        folder = Path(override).expanduser()
        if not folder.is_dir():
            what = "is not a folder" if folder.exists() else "does not exist"
            raise InputError(folder, f"${OVERRIDE_ENV} names this folder, which {what}: fix or unset ${OVERRIDE_ENV}")
        roots.append(folder)
    roots.append(Path(str(resources.files(__name__))))
    return roots


def checkout_root() -> Path:
    """The folder that holds the ``configs`` package: in a source checkout (``make setup`` installs it
    editable) the repository root, beside which ``../shared/data`` lies. The one place pairvo
    derives a path from its own location: the demo's and the renderer's defaults that point at the
    shared data start from here (an installed wheel has no shared data beside it; pass paths)."""
    return Path(str(resources.files(__name__))).parent


def names(kind: str) -> list[str]:
    """The preset names of ``kind`` (``extract``, ``scenarios``, ``synth``), overrides included, sorted."""
    found = set()
    for root in _roots():
        if (root / kind).is_dir():
            found |= {p.stem for p in (root / kind).glob("*.yaml")}
    return sorted(found)


def config_path(kind: str | None, name: str | os.PathLike, what: str | None = None) -> Path:
    """The file for preset ``name`` of ``kind`` (``None``: a top-level config such as ``report``).

    ``name`` with a YAML suffix or a path separator is a user's file, returned as it is (it must exist);
    otherwise it is looked up in ``$PAIRVO_CONFIGS`` and then in the packaged configs. An unknown
    name is a ConfigError naming ``what`` it is (default ``"<kind> preset"``), the closest name and
    the known ones.
    """
    text = str(name)
    if text.endswith((".yaml", ".yml")) or os.sep in text or "/" in text:
        return check_input(Path(text).expanduser(), Expect.FILE, "config file", missing="config file does not exist")
    for root in _roots():
        path = (root / kind / f"{text}.yaml") if kind else (root / f"{text}.yaml")
        if path.is_file():
            return path
    known = names(kind) if kind else sorted(p.stem for p in _roots()[-1].glob("*.yaml"))
    what = what or (f"{kind} preset" if kind else "config")
    raise ConfigError(
        f"unknown {what} {text!r}{closest(text, known)}, expected one of {known} or a path to a YAML file"
    )


class _LineLoader(yaml.SafeLoader):
    """A SafeLoader whose mappings are :class:`~pairvo.core.config.Located`: each key's line is kept."""


def _construct_mapping(loader: _LineLoader, node: yaml.MappingNode) -> Located:
    loader.flatten_mapping(node)
    out = Located(source=loader.name, line=node.start_mark.line + 1)
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in out:
            raise InputError(loader.name, f"duplicate key {key!r}", line=key_node.start_mark.line + 1)
        out[key] = loader.construct_object(value_node, deep=True)
        out.lines[key] = key_node.start_mark.line + 1
    return out


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def parse_yaml(text: str, source: str | os.PathLike = "<yaml>") -> Any:
    """YAML text → Python values, mappings :class:`~pairvo.core.config.Located`; InputError with the line."""
    loader = None
    try:
        loader = _LineLoader(text)  # the reader already refuses unprintable characters here
        loader.name = str(source)
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        raise InputError(source, f"not valid YAML: {problem}", line=None if mark is None else mark.line + 1) from None
    finally:
        if loader is not None:
            loader.dispose()


def load_yaml(path: str | os.PathLike, mapping: bool = True) -> Any:
    """Read a YAML file (see :func:`parse_yaml`); ``mapping``: the top level must be a mapping
    (an empty file is an empty one)."""
    path = check_input(path, Expect.FILE, "YAML file", missing="YAML file does not exist")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(path, "not a UTF-8 text file") from None
    data = parse_yaml(text, path)
    if mapping:
        if data is None:
            return Located(source=str(path))
        if not isinstance(data, dict):
            raise InputError(path, f"expected a mapping at the top level, got {type(data).__name__}", line=1)
    return data


def load_config(kind: str | None, name: str | os.PathLike) -> Located:
    """:func:`config_path` then :func:`load_yaml`: a preset name or a YAML path → its mapping."""
    return load_yaml(config_path(kind, name))
