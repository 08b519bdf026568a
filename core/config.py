"""One config path: a mapping (from YAML, JSON or code) → a frozen dataclass, checked on the way;
one fingerprint of what a config decides.

:func:`build` checks every value against its field's annotation (scalars, ``Literal`` choices,
enums, tuples and lists, ``X | None``, nested dataclasses) and against the :class:`Range` declared
beside it (``Annotated[int, Range(ge=8)]``), and rejects unknown keys naming the closest valid one.
A :class:`Located` mapping (what :func:`configs.load_yaml` returns) carries its file and each key's
line, so every error says ``file:line: section.key must be ..., got ...``. The same declarations
check a config made in code (:func:`check_ranges`, from a dataclass' ``__post_init__``).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import hashlib
import json
import math
import os
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from importlib.util import find_spec
from pathlib import PurePath
from typing import Any, TypeVar

from .errors import ConfigError, FieldError

T = TypeVar("T")


class Located(dict):
    """A dict that knows where it came from: ``source`` (a file name) and ``lines`` (key → 1-based line);
    ``sources``: the file of a key merged in from another one (key → file name; e.g. a chain config's
    overrides of the report config's keys)."""

    def __init__(
        self,
        data: Mapping | typing.Iterable[tuple[Any, Any]] = (),
        source: str | None = None,
        lines: Mapping[str, int] | None = None,
        line: int | None = None,
        sources: Mapping[str, str] | None = None,
    ):
        super().__init__(data)
        self.source = source
        self.lines = dict(lines or {})
        self.line = line  # where the mapping itself starts
        self.sources = dict(sources or {})


def where(data: Any, key: str | None = None, source: str | None = None) -> str:
    """``file:line`` of ``key`` in ``data`` (or of ``data`` itself), as far as it is known."""
    merged = getattr(data, "sources", {}).get(key) if key is not None else None
    src = merged or getattr(data, "source", None) or source or "<config>"
    line = getattr(data, "lines", {}).get(key) if key is not None else None
    if line is None:
        line = getattr(data, "line", None)
    return f"{src}:{line}" if line is not None else str(src)


def locate(data: Any, key: str, source: str | None = None) -> str:
    """``file:line`` of the dotted ``key`` (``camera.far``) in the nested mappings ``data``: the
    deepest part of it that is there (a key left out took its default: its section's line)."""
    parts = key.split(".")
    for part in parts[:-1]:
        inner = data.get(part) if isinstance(data, Mapping) else None
        if not isinstance(inner, Mapping):
            return where(data, part, source)
        source, data = getattr(data, "source", None) or source, inner
    return where(data, parts[-1], source)


def closest(name: str, valid: typing.Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest valid name, or nothing."""
    match = difflib.get_close_matches(str(name), list(valid), n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""


def check_keys(
    data: Mapping, valid: typing.Iterable[str], what: str, source: str | None = None, noun: str = "key"
) -> None:
    """ConfigError at the first key of ``data`` not in ``valid``, naming the closest valid one
    (``noun``: what a key is called, e.g. a baseline's ``option``)."""
    valid = list(valid)
    for key in data:
        if key not in valid:
            raise ConfigError(
                f"{where(data, key, source)}: unknown {noun} {key!r} in {what}{closest(key, valid)}; "
                f"expected one of {sorted(valid)}"
            )


@dataclass(frozen=True)
class Range:
    """The numbers a field takes, declared beside it: ``n_features: Annotated[int, Range(ge=8)] = 2000``;
    on a list field, each of its numbers. ``gt``/``ge``/``lt``/``le``: the bounds (a number outside,
    or not finite, is refused); ``unit`` and ``why`` only word the message.

    :func:`build` checks it when a config is read (the error names the key's ``file:line``),
    :func:`check_ranges` when a dataclass is made in code.

    >>> str(Range(gt=0, le=1)), str(Range(ge=1, le=16, unit="taps")), str(Range(ge=8))
    ('in (0, 1]', '1–16 taps', '>= 8')
    """

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    unit: str = ""
    why: str = ""

    def admits(self, value: Any) -> bool:
        """Whether ``value`` is a finite number within the bounds (a bool is no number here)."""
        if isinstance(value, bool):
            return False
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            return False
        return (
            math.isfinite(v)
            and (self.gt is None or v > self.gt)
            and (self.ge is None or v >= self.ge)
            and (self.lt is None or v < self.lt)
            and (self.le is None or v <= self.le)
        )

    def __str__(self) -> str:
        lo = ("(", self.gt) if self.gt is not None else ("[", self.ge) if self.ge is not None else None
        hi = (")", self.lt) if self.lt is not None else ("]", self.le) if self.le is not None else None
        if lo and hi:
            closed = lo[0] == "[" and hi[0] == "]"
            text = f"{_num(lo[1])}–{_num(hi[1])}" if closed else f"in {lo[0]}{_num(lo[1])}, {_num(hi[1])}{hi[0]}"
        elif lo:
            text = f"{'>' if lo[0] == '(' else '>='} {_num(lo[1])}"
        elif hi:
            text = f"{'<' if hi[0] == ')' else '<='} {_num(hi[1])}"
        else:
            text = "a finite number"
        return text + (f" {self.unit}" if self.unit else "") + (f" ({self.why})" if self.why else "")


def _num(x: float) -> str:
    """A bound as a config file writes it: ``8``, ``0.5``, ``1000000``."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(float(x))


@functools.cache
def _hints(cls: Any) -> dict[str, Any]:
    """The dataclass' field annotations, ``Annotated`` kept (read once per class)."""
    return typing.get_type_hints(cls, include_extras=True)


def _unwrap(tp: Any) -> tuple[Any, bool, tuple[Range, ...]]:
    """``tp`` without ``Annotated`` and ``| None``: (the type, whether None is allowed, its ranges)."""
    ranges: list[Range] = []
    optional = False
    while True:
        if typing.get_origin(tp) is typing.Annotated:
            ranges += [m for m in tp.__metadata__ if isinstance(m, Range)]
            tp = typing.get_args(tp)[0]
            continue
        args = typing.get_args(tp)
        if typing.get_origin(tp) in (typing.Union, types.UnionType) and type(None) in args:
            rest = [a for a in args if a is not type(None)]
            tp, optional = (rest[0] if len(rest) == 1 else typing.Union[tuple(rest)]), True  # noqa: UP007
            continue
        return tp, optional, tuple(ranges)


def _elements(tp: Any, n: int) -> list[Any] | None:
    """The element types of an ``n``-long value of tuple/list type ``tp`` (None: not a list type)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is list or (origin is tuple and len(args) == 2 and args[1] is Ellipsis):
        return [args[0] if args else Any] * n
    if origin is tuple:
        return list(args)
    return None


def _own_problem(tp: Any, ranges: tuple[Range, ...], value: Any, name: str) -> tuple[str, str] | None:
    """(name, what is wrong) when ``value`` (of unwrapped type ``tp``) is outside ``ranges`` (a list:
    any of its numbers) or not one of a ``Literal``'s choices; None when it is within."""
    values = list(value) if isinstance(value, (list, tuple)) else None
    for r in ranges:
        for i, v in enumerate(values if values is not None else [value]):
            if not r.admits(v):
                return (f"{name}[{i}]" if values is not None else name), f"must be {r}, got {v!r}"
    if typing.get_origin(tp) is typing.Literal and value not in typing.get_args(tp):
        return name, f"must be one of {list(typing.get_args(tp))}, got {value!r}"
    return None


def _range_problem(tp: Any, value: Any, name: str) -> tuple[str, str] | None:
    """:func:`_own_problem` of ``value`` of type ``tp`` (``Annotated`` or not) and of each element of a list."""
    tp, _, ranges = _unwrap(tp)
    if value is None:
        return None
    problem = _own_problem(tp, ranges, value, name)
    if problem or not isinstance(value, (list, tuple)):
        return problem
    for i, (t, v) in enumerate(zip(_elements(tp, len(value)) or [], value)):
        problem = _range_problem(t, v, f"{name}[{i}]")
        if problem:
            return problem
    return None


def check_ranges(obj: Any) -> None:
    """:class:`~pairvo.core.errors.FieldError` at the first field of dataclass ``obj`` outside its
    declared :class:`Range` or ``Literal`` choices: the check of a config made in code, which its
    ``__post_init__`` calls (:func:`build` has checked a file's values, with their lines, before)."""
    cls: Any = type(obj)
    hints = _hints(cls)
    for f in dataclasses.fields(obj):
        problem = _range_problem(hints.get(f.name, Any), getattr(obj, f.name), f.name)
        if problem:
            raise FieldError(*problem)


def _convert(tp: Any, value: Any, data: Any, key: str, name: str, source: str | None) -> Any:
    """``value`` of field ``key`` of ``data`` as type ``tp`` (``name``: how messages call it, e.g.
    ``detect.n_features`` or ``synth[2].frames``), checked against its type and declared ranges."""
    at = where(data, key, source)
    tp, optional, ranges = _unwrap(tp)
    if value is None:
        if optional or tp is Any:
            return None
        raise ConfigError(f"{at}: {name} may not be empty")
    value = _typed(tp, value, data, key, name, source, at)  # a list's elements are checked there
    problem = _own_problem(tp, ranges, value, name)
    if problem:
        raise ConfigError(f"{at}: {problem[0]} {problem[1]}")
    return value


def _typed(tp: Any, value: Any, data: Any, key: str, name: str, source: str | None, at: str) -> Any:
    origin = typing.get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{at}: {name} must be a mapping, got {value!r}")
        return build(tp, value, source, what=name)
    if isinstance(tp, type) and issubclass(tp, Enum):
        try:
            return tp(value)
        except ValueError:
            choices = [m.value for m in tp]
            raise ConfigError(
                f"{at}: {name} is {value!r}{closest(value, map(str, choices))}; expected one of {choices}"
            ) from None
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        kinds = {type(c) for c in allowed}
        kind = kinds.pop() if len(kinds) == 1 else None
        typed = _scalar(kind, value) if kind is not None and kind in _SCALARS else value
        if typed is None or typed not in allowed:
            hint = closest(value, map(str, allowed)) if isinstance(value, str) else ""
            raise ConfigError(f"{at}: {name} must be one of {list(allowed)}, got {value!r}{hint}")
        return typed
    if origin in (tuple, list):
        args = typing.get_args(tp)
        if isinstance(value, (str, int, float)) and (origin is list or args[-1:] == (Ellipsis,)):
            value = [value]  # one value is a list of one (a string is no list of its letters)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{at}: {name} must be a list, got {value!r}")
        inner = _elements(tp, len(value))
        assert inner is not None
        if len(inner) != len(value):
            raise ConfigError(f"{at}: {name} must be a list of {len(inner)}, got {_listed(value)!r}")
        out = [_convert(t, v, data, key, f"{name}[{i}]", source) for i, (t, v) in enumerate(zip(inner, value))]
        return out if origin is list else tuple(out)
    if origin in (dict, Mapping) or tp in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{at}: {name} must be a mapping, got {value!r}")
        return value
    if tp is PurePath or (isinstance(tp, type) and issubclass(tp, PurePath)):
        if not isinstance(value, (str, os.PathLike)) or isinstance(value, bool):
            raise ConfigError(f"{at}: {name} must be a path, got {value!r}")
        return value
    if tp in _SCALARS:
        scalar = _scalar(tp, value)
        if scalar is None:
            raise ConfigError(f"{at}: {name} must be {_SCALARS[tp]}, got {value!r}")
        return scalar
    return value


def _listed(value: Any) -> Any:
    """Tuples as lists, so a message shows a value as the YAML file wrote it."""
    return [_listed(v) for v in value] if isinstance(value, (list, tuple)) else value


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
    noun: str = "key",
) -> T:
    """``cls(**data)``, checked: the one way a config mapping becomes its dataclass.

    Each value is checked against its field's annotation before the dataclass is made: ``bool``,
    ``int``, ``float`` (finite), ``str``, ``Literal[...]`` choices, enums (from their values),
    ``tuple[...]``/``list[...]`` (from lists, each element checked; one value is a list of one),
    ``X | None``, paths, mappings and nested dataclasses (from nested mappings); and against the
    :class:`Range` declared beside it (``Annotated[int, Range(ge=8)]``). Then the dataclass' own
    checks across fields run (its ``__post_init__``). Unknown keys (other than ``ignore``) name the
    closest valid one (``noun``: what a key is called in the message).

    Every refusal is a :class:`~pairvo.core.errors.ConfigError` ``file:line: section.key must be ...,
    got ...``: the key's line for a :class:`Located` mapping (a :class:`~pairvo.core.errors.FieldError`
    of the dataclass' own checks at the line of the key it names, any other refusal at the section's).
    ``what`` is the section's name in messages (none at the top level).

    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class Opt:
    ...     lr: typing.Annotated[float, Range(gt=0)] = 0.003
    >>> build(Opt, {"lr": 0.01})
    Opt(lr=0.01)
    >>> build(Opt, {"l_r": 0.01}, "train.yaml")
    Traceback (most recent call last):
    pairvo.core.errors.ConfigError: train.yaml: unknown key 'l_r' in Opt (did you mean 'lr'?); expected one of ['lr']
    >>> build(Opt, {"lr": -1}, "train.yaml", what="train")
    Traceback (most recent call last):
    pairvo.core.errors.ConfigError: train.yaml: train.lr must be > 0, got -1
    """
    name = what or cls.__name__
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where(data, None, source)}: {name} must be a mapping, got {type(data).__name__}")
    if not dataclasses.is_dataclass(cls):  # the TypeError dataclasses.fields raises; narrows cls for it
        raise TypeError("must be called with a dataclass type or instance")
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    ignored = set(ignore)
    check_keys(
        {k: v for k, v in data.items() if k not in ignored}
        if not isinstance(data, Located)
        else _subset(data, ignored),
        fields,
        name,
        source,
        noun,
    )
    prefix = f"{what}." if what else ""
    kwargs = {
        k: _convert(hints.get(k, Any), v, data, k, prefix + k, source) for k, v in data.items() if k not in ignored
    }
    try:
        return cls(**kwargs)
    except FieldError as exc:  # the dataclass' own check, naming its key: at that key's line
        raise ConfigError(f"{locate(data, exc.key, source)}: {prefix}{exc}") from None
    except ConfigError as exc:  # a check that names its keys itself: at the section's line
        raise ConfigError(f"{where(data, None, source)}: {' '.join(str(exc).split())}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where(data, None, source)}: {name}: {' '.join(str(exc).split())}") from None


def _subset(data: Located, ignored: set[str]) -> Located:
    return Located(
        {k: v for k, v in data.items() if k not in ignored}, data.source, data.lines, data.line, data.sources
    )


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
