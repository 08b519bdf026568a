"""One config path: a mapping (from YAML, JSON or code) → a frozen dataclass, checked on the way;
one fingerprint of what a config decides.

:func:`build` recurses into nested dataclasses, turns strings into enums and lists into tuples,
and rejects unknown keys naming the closest valid one. A :class:`Located` mapping (what
:func:`configs.load_yaml` returns) carries its file and each key's line, so every error says
``file:line: what was expected``.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import os
import types
import typing
from collections.abc import Mapping
from enum import Enum
from importlib.util import find_spec
from pathlib import PurePath
from typing import Any, TypeVar

from .errors import ConfigError

T = TypeVar("T")


class Located(dict):
    """A dict that knows where it came from: ``source`` (a file name) and ``lines`` (key → 1-based line)."""

    def __init__(
        self,
        data: Mapping | typing.Iterable[tuple[Any, Any]] = (),
        source: str | None = None,
        lines: Mapping[str, int] | None = None,
        line: int | None = None,
    ):
        super().__init__(data)
        self.source = source
        self.lines = dict(lines or {})
        self.line = line  # where the mapping itself starts


def where(data: Any, key: str | None = None, source: str | None = None) -> str:
    """``file:line`` of ``key`` in ``data`` (or of ``data`` itself), as far as it is known."""
    src = getattr(data, "source", None) or source or "<config>"
    line = getattr(data, "lines", {}).get(key) if key is not None else None
    if line is None:
        line = getattr(data, "line", None)
    return f"{src}:{line}" if line is not None else str(src)


def closest(name: str, valid: typing.Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest valid name, or nothing."""
    match = difflib.get_close_matches(str(name), list(valid), n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""


def check_keys(data: Mapping, valid: typing.Iterable[str], what: str, source: str | None = None) -> None:
    """ConfigError at the first key of ``data`` not in ``valid``, naming the closest valid one."""
    valid = list(valid)
    for key in data:
        if key not in valid:
            raise ConfigError(
                f"{where(data, key, source)}: unknown key {key!r} in {what}{closest(key, valid)}; "
                f"expected one of {sorted(valid)}"
            )


def _strip_optional(tp: Any) -> tuple[Any, bool]:
    args = typing.get_args(tp)
    if typing.get_origin(tp) in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return (rest[0] if len(rest) == 1 else typing.Union[tuple(rest)]), True  # noqa: UP007 (built at run time)
    return tp, False


def _convert(tp: Any, value: Any, data: Any, key: str, what: str, source: str | None) -> Any:
    tp, optional = _strip_optional(tp)
    if value is None:
        if optional or tp is Any:
            return None
        raise ConfigError(f"{where(data, key, source)}: {what}.{key} may not be empty")
    origin = typing.get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        return build(tp, value, source, what=f"{what}.{key}")
    if isinstance(tp, type) and issubclass(tp, Enum):
        try:
            return tp(value)
        except ValueError:
            choices = [m.value for m in tp]
            raise ConfigError(
                f"{where(data, key, source)}: {what}.{key} is {value!r}{closest(value, map(str, choices))}; "
                f"expected one of {choices}"
            ) from None
    if origin is tuple and isinstance(value, (str, int, float)) and typing.get_args(tp)[-1:] == (Ellipsis,):
        value = [value]  # one value is a list of one (a string is no list of its letters)
    if origin is tuple and isinstance(value, (list, tuple)):
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            # elements of a plain type are checked by the dataclass (a list of seeds says so as a whole)
            if args[0] in _SCALARS:
                return tuple(value)
            return tuple(_convert(args[0], v, data, key, what, source) for v in value)
        return tuple(value)
    if tp in _SCALARS:
        scalar = _scalar(tp, value)
        if scalar is None:
            raise ConfigError(f"{where(data, key, source)}: {what}: {key} must be {_SCALARS[tp]}, got {value!r}")
        return scalar
    return value


#: the plain field types a config value is checked against, and how an error names them
_SCALARS: dict[Any, str] = {bool: "true or false", int: "an integer", float: "a finite number", str: "a string"}


def _scalar(tp: type, value: Any) -> Any:
    """``value`` as a ``tp`` field (bool, int, float, str), or None when it is not one: a library
    would otherwise get ``2000.7`` features, NaN, or ``"no"`` (a true string) for false. Spellings
    that mean one value are taken, as preset files write them (``"3"`` or ``3.0`` for an integer,
    a number as a name); a valid value is returned as it is (fingerprints do not change)."""
    if tp is bool:
        return value if isinstance(value, bool) else None
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):  # True is no number here
        return None
    if tp is str:
        return str(value)
    try:
        number = int(value) if tp is int and isinstance(value, str) else float(value)
    except (ValueError, OverflowError):
        return None
    if not math.isfinite(number):
        return None
    if tp is int:
        return int(number) if float(number).is_integer() else None
    return number if isinstance(value, str) else value


def build(
    cls: type[T],
    data: Mapping[str, Any] | None,
    source: str | None = None,
    what: str | None = None,
    ignore: typing.Iterable[str] = (),
) -> T:
    """``cls(**data)``, checked: nested dataclasses built from nested mappings, enums from their values,
    tuples from lists. Unknown keys (other than ``ignore``), bad choices and values the dataclass
    refuses raise :class:`~pairvo.core.errors.ConfigError` with ``file:line``.

    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class Opt:
    ...     lr: float = 0.003
    >>> build(Opt, {"lr": 0.01})
    Opt(lr=0.01)
    >>> build(Opt, {"l_r": 0.01}, "train.yaml")
    Traceback (most recent call last):
    pairvo.core.errors.ConfigError: train.yaml: unknown key 'l_r' in Opt (did you mean 'lr'?); expected one of ['lr']
    """
    what = what or cls.__name__
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where(data, None, source)}: {what} must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    if not dataclasses.is_dataclass(cls):  # the TypeError dataclasses.fields raises; narrows cls for it
        raise TypeError("must be called with a dataclass type or instance")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    ignored = set(ignore)
    check_keys(
        {k: v for k, v in data.items() if k not in ignored}
        if not isinstance(data, Located)
        else _subset(data, ignored),
        fields,
        what,
        source,
    )
    kwargs = {k: _convert(hints.get(k, Any), v, data, k, what, source) for k, v in data.items() if k not in ignored}
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where(data, None, source)}: {what}: {' '.join(str(exc).split())}") from None
    except ConfigError as exc:  # a range check of the dataclass: it names the key, this adds the file
        raise ConfigError(f"{where(data, None, source)}: {exc}") from None


def _subset(data: Located, ignored: set[str]) -> Located:
    return Located({k: v for k, v in data.items() if k not in ignored}, data.source, data.lines, data.line)


def to_plain(obj: Any) -> Any:
    """Dataclasses, enums, tuples and paths → JSON-ready dicts, values, lists and strings."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Enum):
        return obj.value
    if isinstance(obj, Mapping):
        return {str(k): to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, PurePath):
        return str(obj)
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalars
        return obj.item()
    return obj


def fingerprint(obj: Any, digits: int = 16) -> str:
    """``digits`` hex digits of SHA-256 over the canonical JSON of ``obj`` (keys sorted; dataclasses,
    enums and paths as :func:`to_plain` makes them). The one hash pairvo keys its artifacts by
    (feature datasets, runs, baseline fits, renders)."""
    blob = json.dumps(to_plain(obj), sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:digits]


def source_digest(paths: typing.Iterable[str | os.PathLike], digits: int = 64) -> str:
    """``digits`` hex digits of SHA-256 over the bytes of ``paths``, read in the order given.

    What pairvo keys an artifact's *code* by (a code version: the source files that decide its
    content, e.g. :func:`pairvo.models.feature_spec.code_version`) and what identifies one file (a single path
    gives that file's plain SHA-256, e.g. an ONNX export's ``source_sha256``). A missing file is
    an error, so a list naming a module that was renamed fails loudly instead of hashing less."""
    h = hashlib.sha256()
    for path in paths:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()[:digits]


def code_digest(modules: typing.Iterable[str], digits: int = 64) -> str:
    """:func:`source_digest` of the source files of ``modules`` (dotted names, found without importing
    them): a code version over an explicit list of modules. A name that is not a module is an error."""
    paths = []
    for name in modules:
        spec = find_spec(name)
        if spec is None or spec.origin is None:
            raise ImportError(f"code_digest: no module {name} (a module list names something that is gone)")
        paths.append(spec.origin)
    return source_digest(paths, digits)
