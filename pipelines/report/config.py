"""The scenario report's configuration: ``configs/report.yaml`` (or a user's file) → a frozen
:class:`ReportConfig`, checked when it is read.

Unknown keys fail with ``file:line`` and the closest valid key (:func:`pairvo.core.config.build`); so do
bad values (an unknown method, night variant or normalisation, a turn threshold ≤ 0, a real set
name that is not a plain name or clashes with another test set's). Relative paths (``features``,
``runs``, each ``real.clips`` folder, a ``baselines`` path) are taken from a base folder:
the folder the command runs in for ``scenario-report`` (relative to the working directory, as
the packaged ``report.yaml`` expects when run from the checkout), the one the demo names for
``make demo``. ``baselines`` may also be a config name (``baselines``: ``configs/baselines.yaml``
or ``$PAIRVO_CONFIGS``' own).
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pairvo import configs
from pairvo.core.config import Located, Range, build, check_keys, check_ranges, closest
from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M
from pairvo.core.errors import FieldError, InputError
from pairvo.core.limits import CAMERA_HEIGHT, MAX_SCALE
from pairvo.core.metrics import TURN_THRESHOLD_DEG_S
from pairvo.core.scenarios import ALL, SCENARIOS, TRAIN_SCENARIOS
from pairvo.features.detect import Normalise
from pairvo.models.train_config import TrainConfig
from pairvo.pipelines.report.derived import NIGHT_VARIANTS
from pairvo.pipelines.training.scenario import TRAIN_KEYS

#: the derived-night test sets (kind "derived"), one per night variant, made from the first real clip
DERIVED_SETS = {f"kitti_{v}": "derived" for v in NIGHT_VARIANTS}
#: a real set's name: it names a scenario of the feature dataset (a Parquet partition) and a folder
REAL_SET_NAME = re.compile(r"[a-z][a-z0-9_]*")
#: the normalisations the report compares on its real and derived sets unless the config says otherwise
COMPARE_NORMALISATIONS = ("none", "auto", "clahe", "blur_clahe")
#: the keys a report config must give (the others have defaults)
REQUIRED_KEYS = ("features", "runs", "train_scenarios", "test_scenarios", "methods")


def known_methods() -> tuple[str, ...]:
    """The names a report config may list: pairvo_lstm (trained here), pairvo_shipped (the shipped
    model of each train scenario, :mod:`pairvo.models.pretrained`, scored as shipped) and every
    :class:`pairvo.pipelines.baselines.BaselineKind`."""
    from pairvo.pipelines.baselines import (
        BaselineKind,  # pairvo.pipelines.baselines imports torch: not to read a config
    )

    return ("pairvo_lstm", "pairvo_shipped", *[k.value for k in BaselineKind])


def _choices(value: Any, key: str, valid: list[str], unknown_word: str) -> bool | tuple[str, ...]:
    """``true`` (or empty: all), ``false`` (none) or a list of names from ``valid`` (a single name
    is a list of one), as :class:`RealConfig` keeps them. A FieldError of ``key`` says what was wrong."""
    if value is None or isinstance(value, bool):
        return True if value is None else value
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise FieldError(key, f"must be true, false or a list of {valid}, got {value!r}")
    unknown = sorted(set(value) - set(valid))
    if unknown:
        raise FieldError(key, f"names unknown {unknown_word}(s) {unknown}, expected some of {valid}")
    return tuple(value)


def _refuse_clip(clips: Any, name: Any, what: str) -> None:
    """Refuse ``real.clips``' entry ``name``: InputError at its line when ``clips`` came from a file
    (a :class:`Located` mapping), else ValueError (:func:`pairvo.core.config.build` adds the file)."""
    source = getattr(clips, "source", None)
    if source:
        raise InputError(source, what, line=getattr(clips, "lines", {}).get(name))
    raise ValueError(what)


def _clip_folders(value: Any) -> Located:
    """``real.clips`` as {set name: folder Path}, a :class:`Located` mapping that keeps each name's
    line (a bad entry, or later a missing folder, is reported there: :func:`check_real_clips`)."""
    if value is None:
        return Located()
    if not isinstance(value, Mapping):
        raise FieldError("clips", f"must map a test set name to a real KITTI clip folder, got {value!r}")
    folders: dict[str, str] = {}
    for name, folder in value.items():
        if not isinstance(name, str) or not REAL_SET_NAME.fullmatch(name):
            _refuse_clip(value, name, f"real.clips: set name {name!r} must be lower-case letters, digits and _")
        if name in DERIVED_SETS or name in TRAIN_SCENARIOS:
            taken = "a derived-night set" if name in DERIVED_SETS else "a train scenario"
            _refuse_clip(value, name, f"real.clips: set name {name!r} is {taken}'s name; give the clip another name")
        if not isinstance(folder, (str, os.PathLike)) or not str(folder):
            _refuse_clip(value, name, f"real.clips.{name} must be a folder (a real KITTI clip), got {folder!r}")
        key = os.path.normpath(str(folder))
        if key in folders:
            _refuse_clip(value, name, f"real.clips: {folders[key]} and {name} are the same folder {str(folder)!r}")
        folders[key] = name
    return Located(
        {k: Path(v) for k, v in value.items()},
        getattr(value, "source", None),
        getattr(value, "lines", None),
        getattr(value, "line", None),
    )


@dataclass(frozen=True)
class GoalsConfig:
    """The thresholds of the report's goals on each real clip (the other goals compare methods)."""

    #: the LSTM's final drift on each real clip (anchored, unaligned) at most this [% of distance]
    real_drift_pct_max: Annotated[float, Range(ge=0)] = 3.0
    #: the LSTM's speed RMSE on each real clip at most this [m/s]
    real_speed_rmse_mps_max: Annotated[float, Range(ge=0)] = 1.0

    def __post_init__(self) -> None:
        check_ranges(self)
        for name in ("real_drift_pct_max", "real_speed_rmse_mps_max"):
            object.__setattr__(self, name, float(getattr(self, name)))


@dataclass(frozen=True)
class RealConfig:
    """``real:``: the real KITTI clips, the derived-night copies of the first and what is measured on them."""

    #: {test set name: real KITTI clip folder (KITTI layout, read in place)}, each a test set of kind
    #: "real" scored by every method, in this order; none or empty: no real test sets
    clips: Mapping[str, Any] | None = None
    #: resize factor to the renderer's resolution
    scale: Annotated[float, Range(gt=0, le=MAX_SCALE)] = 0.5
    #: derived-night copies of the first clip (:data:`pairvo.pipelines.report.derived.NIGHT_VARIANTS`): true = all,
    #: false = none, or names
    derived_night: bool | tuple[str, ...] | None = True
    #: illumination normalisations compared on the real and derived sets: true = :data:`COMPARE_NORMALISATIONS`,
    #: false or [] = off, or ``pairvo.features.detect.Normalise`` names
    compare_normalisations: bool | tuple[str, ...] | None = True
    #: the train scenario whose models are scored on real data (the last one trained when it is not)
    model_from: str = ALL
    #: the real clips' camera height above the road [m] (one car, one camera mount; the range every
    #: reader of a camera height accepts)
    camera_height_m: Annotated[float, CAMERA_HEIGHT] = DEFAULT_CAMERA_HEIGHT_M

    def __post_init__(self) -> None:
        check_ranges(self)
        object.__setattr__(self, "clips", _clip_folders(self.clips))
        object.__setattr__(self, "scale", float(self.scale))
        object.__setattr__(self, "camera_height_m", float(self.camera_height_m))
        object.__setattr__(
            self, "derived_night", _choices(self.derived_night, "derived_night", sorted(NIGHT_VARIANTS), "variant")
        )
        object.__setattr__(
            self,
            "compare_normalisations",
            _choices(self.compare_normalisations, "compare_normalisations", [m.value for m in Normalise], "method"),
        )

    @property
    def real_sets(self) -> list[str]:
        """The real clips' set names, in the config's order."""
        return list(self.clips or {})

    @property
    def derived_from(self) -> str | None:
        """The real set the derived-night copies are made from: the first clip (None without clips)."""
        return next(iter(self.clips or {}), None)

    def set_kinds(self) -> dict[str, str]:
        """{set name: "real" or "derived"} of every test set the real clips make (the derived ones
        only where ``derived_night`` asks for them and there is a clip to derive them from)."""
        derived = [f"kitti_{v}" for v in night_variants(self)] if self.clips else []
        return {**dict.fromkeys(self.real_sets, "real"), **{d: DERIVED_SETS[d] for d in derived}}


def check_real_clips(real: RealConfig) -> None:
    """Every ``real.clips`` folder is there, else InputError at its line of the config (the folder
    itself when the config did not come from a file)."""
    clips = real.clips or Located()
    for name, folder in clips.items():
        if not Path(folder).is_dir():
            source, line = getattr(clips, "source", None), getattr(clips, "lines", {}).get(name)
            what = f"real.clips.{name}: the real KITTI clip {str(folder)!r} is not a folder (see ../shared/data)"
            if source is None:
                raise InputError(folder, f"real.clips.{name}: the real KITTI clip is missing")
            raise InputError(source, what, line=line)


def night_variants(real: RealConfig) -> list[str]:
    """The derived-night variants ``real.derived_night`` asks for: true (default) → all of
    :data:`pairvo.pipelines.report.derived.NIGHT_VARIANTS`, false → none, or the listed ones."""
    if real.derived_night is True:
        return list(NIGHT_VARIANTS)
    if real.derived_night is False:
        return []
    assert real.derived_night is not None  # RealConfig.__post_init__ turns none (empty) into true
    return list(dict.fromkeys(real.derived_night))


def normalisation_methods(real: RealConfig, preset: str) -> list[str]:
    """The normalisations ``real.compare_normalisations`` asks for (``pairvo.features.detect.Normalise``
    values): true → :data:`COMPARE_NORMALISATIONS`, false or [] → none (the comparison is off), or
    the list. The feature dataset's own setting ``preset`` is always among them (added last when the
    list lacks it)."""
    chosen = real.compare_normalisations
    if chosen is False:
        return []
    assert chosen is not None  # RealConfig.__post_init__ turns none (empty) into true
    wanted = list(COMPARE_NORMALISATIONS) if chosen is True else list(chosen)
    if not wanted:
        return []
    return list(dict.fromkeys([*wanted, preset]))


@dataclass(frozen=True)
class ReportConfig:
    """``configs/report.yaml``: the report's data, its train × test grid, methods and goals."""

    #: the Parquet feature dataset with train/val/test sequences of each scenario
    features: Path
    #: trained models (reused when their fingerprint matches)
    runs: Path
    #: one model of each method per entry (:data:`pairvo.core.scenarios.TRAIN_SCENARIOS`)
    train_scenarios: tuple[str, ...]
    #: the synthetic test splits (the matrices' columns)
    test_scenarios: tuple[str, ...]
    #: pairvo_lstm and baselines (:func:`known_methods`)
    methods: tuple[str, ...]
    # real, lstm, paired_routes and goals may be empty in YAML (None, hence their types); __post_init__
    # gives them their defaults, so they are never None after it
    real: RealConfig | None = field(default_factory=RealConfig)
    #: overrides of ``configs/scenarios/<name>.yaml``'s ``train:`` section (checked by train-lstm)
    lstm: Mapping[str, Any] | None = field(default_factory=dict)
    #: the baselines' own settings: a config name or a YAML path; none: the packaged ``baselines``
    baselines: Path | None = None
    #: a pair turns when |ground-truth yaw change| / dt exceeds this [°/s]
    turn_threshold_deg_s: Annotated[float, Range(gt=0, unit="°/s")] = TURN_THRESHOLD_DEG_S
    #: {night test set: day test set} rendered along the same route (the day → night table)
    paired_routes: Mapping[str, str] | None = field(default_factory=dict)
    goals: GoalsConfig | None = field(default_factory=GoalsConfig)
    #: training seeds: every seeded method (pairvo_lstm, the baselines whose config has a ``seed``) is
    #: trained once per seed; the report's tables use the first seed's models, the spread all of them
    seeds: tuple[Annotated[int, Range(ge=0)], ...] = (0,)

    def __post_init__(self) -> None:
        for name in ("features", "runs"):
            object.__setattr__(self, name, Path(getattr(self, name)))
        if self.baselines is not None:
            object.__setattr__(self, "baselines", Path(self.baselines))
        for name in ("train_scenarios", "test_scenarios", "methods"):
            value = getattr(self, name)
            object.__setattr__(self, name, (value,) if isinstance(value, str) else tuple(value))
        object.__setattr__(self, "real", self.real or RealConfig())
        object.__setattr__(self, "goals", self.goals or GoalsConfig())
        object.__setattr__(self, "lstm", dict(self.lstm or {}))
        if not self.train_scenarios:
            raise FieldError("train_scenarios", f"is empty: give at least one of {list(TRAIN_SCENARIOS)}")
        for train in self.train_scenarios:
            if train not in TRAIN_SCENARIOS:
                raise FieldError(
                    "train_scenarios",
                    f"names an unknown train scenario {train!r}{closest(train, TRAIN_SCENARIOS)}, "
                    f"expected some of {list(TRAIN_SCENARIOS)}",
                )
        known = known_methods()
        unknown = set(self.methods) - set(known)
        if unknown:
            raise FieldError("methods", f"names unknown method(s) {sorted(unknown)}, expected some of {sorted(known)}")
        paired = self.paired_routes or {}
        if not isinstance(paired, Mapping) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in paired.items()
        ):
            raise FieldError("paired_routes", f"must map a night test set to its day test set, got {paired!r}")
        object.__setattr__(self, "paired_routes", dict(paired))
        synthetic = {*self.test_scenarios, *SCENARIOS, *paired, *paired.values()}
        assert self.real is not None  # filled above
        for name in self.real.real_sets:
            if name in synthetic:
                _refuse_clip(self.real.clips, name, f"real.clips: set name {name!r} is also a synthetic test set's")
        check_ranges(self)
        object.__setattr__(self, "turn_threshold_deg_s", float(self.turn_threshold_deg_s))
        object.__setattr__(self, "seeds", _seeds(self.seeds))
        lstm = self.lstm or {}
        if "seed" in lstm:  # one place for the seed: the LSTM is trained once per entry of seeds
            raise FieldError("lstm.seed", f"is the report's seeds: give seeds: [{lstm['seed']}] instead")

    @property
    def real_model_from(self) -> str:
        """``real.model_from`` when it is trained here, else the last train scenario (e.g. a report
        trained on one scenario only)."""
        assert self.real is not None  # __post_init__ fills it
        return self.real.model_from if self.real.model_from in self.train_scenarios else self.train_scenarios[-1]

    def resolved(self, base: Path) -> ReportConfig:
        """This config with its relative paths taken from ``base``, and ``baselines`` found by name."""

        def under(p: Path | None) -> Path | None:
            return None if p is None or p.is_absolute() else base / p

        assert self.real is not None  # __post_init__ fills it
        baselines = self.baselines
        if baselines is not None:
            text = str(baselines)
            baselines = under(baselines) or baselines if _is_path(text) else configs.config_path(None, text)
        return dataclasses.replace(
            self,
            features=under(self.features) or self.features,
            runs=under(self.runs) or self.runs,
            baselines=baselines,
            real=dataclasses.replace(self.real, clips=_resolved_clips(self.real.clips or Located(), under)),
        )


def _resolved_clips(clips: Mapping[str, Any], under) -> Located:
    """``clips`` with each relative folder taken from the base (``under``), keeping their lines."""
    return Located(
        {k: under(Path(v)) or Path(v) for k, v in clips.items()},
        getattr(clips, "source", None),
        getattr(clips, "lines", None),
        getattr(clips, "line", None),
    )


def _seeds(value: Any) -> tuple[int, ...]:
    """``seeds`` as a tuple of distinct non-negative ints (an int alone is a list of one); a
    FieldError says what was wrong (a file's seeds are typed and bounded by :func:`pairvo.core.config.build`)."""
    seeds = [value] if isinstance(value, int) and not isinstance(value, bool) else value
    if not isinstance(seeds, (list, tuple)) or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise FieldError("seeds", f"must be a list of non-negative integers, got {value!r}")
    if not seeds:
        raise FieldError("seeds", "is empty: give at least one training seed, e.g. seeds: [0]")
    if any(s < 0 for s in seeds):
        raise FieldError("seeds", f"must be non-negative, got {list(seeds)}")
    if len(set(seeds)) != len(seeds):
        raise FieldError("seeds", f"must be distinct, got {list(seeds)}")
    return tuple(int(s) for s in seeds)


def _is_path(text: str) -> bool:
    """A YAML path rather than a config name (the rule of :func:`configs.config_path`)."""
    return text.endswith((".yaml", ".yml")) or os.sep in text or "/" in text


def report_config_path(name: str | os.PathLike = "report") -> Path:
    """The report config's file: a name in ``$PAIRVO_CONFIGS`` or the packaged configs, or a YAML path."""
    text = str(name)
    if _is_path(text) and not Path(text).expanduser().is_file():
        raise InputError(text, "report config not found")
    return configs.config_path(None, name)


def read_report_mapping(name: str | os.PathLike = "report") -> Located:
    """The report config's YAML as a :class:`~pairvo.core.config.Located` mapping (before it is checked)."""
    return configs.load_yaml(report_config_path(name))


def report_config(data: Mapping[str, Any], base: Path, source: str | os.PathLike | None = None) -> ReportConfig:
    """A report config mapping → :class:`ReportConfig`, its relative paths taken from ``base``. Its
    ``lstm:`` overrides are checked as the scenario configs' ``train:`` section is (train-lstm's)."""
    where = source or getattr(data, "source", None) or "<report config>"
    for key in REQUIRED_KEYS:
        if key not in data:
            raise InputError(where, f"missing key {key!r}")
    src = None if source is None else str(source)
    conf = build(ReportConfig, data, src)
    lstm = data.get("lstm")
    if isinstance(lstm, Mapping) and lstm:
        check_keys(lstm, TRAIN_KEYS, "lstm", src)
        build(TrainConfig, lstm, src, what="lstm")
    return conf.resolved(Path(base))


def load_report_config(name: str | os.PathLike = "report", base: str | os.PathLike | None = None) -> ReportConfig:
    """Read and check a report config (a name or a YAML path); relative paths are taken from
    ``base`` (default: the working directory)."""
    data = read_report_mapping(name)
    return report_config(data, Path.cwd() if base is None else Path(base))
