"""A scenario config of ``train-lstm`` (``configs/scenarios/<name>.yaml`` or a YAML file) → a frozen
:class:`ScenarioConfig`, checked when it is read.

The file's ``train:`` section is a :class:`pairvo.models.train_config.TrainConfig`; its top-level ``net:``
(MotionNet options) and ``trainer:`` (Lightning Trainer arguments) sections are that config's
``net`` and ``trainer``. Unknown keys fail with ``file:line`` and the closest valid key
(:func:`pairvo.core.config.build`); a missing required key names the file.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pairvo import configs
from pairvo.core.config import Located, Range, build, check_keys, check_ranges, to_plain, where
from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M
from pairvo.core.errors import ConfigError, FieldError, InputError
from pairvo.core.limits import CAMERA_HEIGHT
from pairvo.models.feature_spec import PAIR_FEATURES, TOKEN_FEATURES, default_net_config
from pairvo.models.net_config import MotionNetConfig
from pairvo.models.train_config import TrainConfig

#: MotionNet options the feature dataset sets (its column counts), never a config's
DATASET_NET_KEYS = ("token_dim", "pair_dim")
#: keys a scenario config must give (the others have defaults)
REQUIRED_KEYS = ("scenario", "train_scenarios", "features", "runs", "train")
#: the keys of a file's ``train:`` section: every TrainConfig option but the two top-level sections
TRAIN_KEYS = tuple(f.name for f in dataclasses.fields(TrainConfig) if f.name not in ("net", "trainer"))


@dataclass(frozen=True)
class Splits:
    """Which split labels of the feature dataset train and validate."""

    train: str = "train"
    val: str = "val"


@dataclass(frozen=True)
class ScenarioConfig:
    """One LSTM training run: what it trains on (scenarios, splits, token budget, camera height),
    where it reads and writes (``features``, ``runs``) and how it trains (``train``)."""

    scenario: str  # the run's name: run folders are <scenario>-<fingerprint>
    train_scenarios: tuple[str, ...]  # the dataset scenarios whose splits it trains and validates on
    features: str  # the Parquet dataset written by extract-features
    runs: str  # the folder of run folders
    train: TrainConfig
    preset: str | None = None  # the extraction preset the dataset must have ("any"/None: any)
    splits: Splits = field(default_factory=Splits)
    tokens_per_pair: Annotated[int, Range(ge=1)] = 128  # token budget per pair
    #: m, for pairs whose source records none (real footage); the range every reader of a camera height accepts
    camera_height_m: Annotated[float, CAMERA_HEIGHT] = DEFAULT_CAMERA_HEIGHT_M
    source: str | None = None  # the file it was read from (not part of the run's content)

    def __post_init__(self) -> None:
        # one type downstream, whatever the YAML or an override gave (a path, a number as a name)
        for name in ("scenario", "features", "runs"):
            object.__setattr__(self, name, str(getattr(self, name)))
        object.__setattr__(self, "train_scenarios", tuple(str(s) for s in self.train_scenarios))
        if self.preset is not None:
            object.__setattr__(self, "preset", str(self.preset))
        if not self.train_scenarios:
            raise FieldError("train_scenarios", "is empty: name at least one scenario of the dataset")
        check_ranges(self)
        object.__setattr__(self, "tokens_per_pair", int(self.tokens_per_pair))
        object.__setattr__(self, "camera_height_m", float(self.camera_height_m))

    def override(
        self,
        *,
        features: str | os.PathLike | None = None,
        runs: str | os.PathLike | None = None,
        preset: str | None = None,
        train: Mapping[str, Any] | None = None,
        net: Mapping[str, Any] | None = None,
        trainer: Mapping[str, Any] | None = None,
    ) -> ScenarioConfig:
        """A copy with ``features``, ``runs``, ``preset`` replaced where given and ``train`` options,
        ``net`` and ``trainer`` entries set key by key (train keys are checked as the file's are)."""
        changes: dict[str, Any] = {
            k: v for k, v in (("features", features), ("runs", runs), ("preset", preset)) if v is not None
        }
        options: dict[str, Any] = {}
        if train:
            check_keys(train, TRAIN_KEYS, "train", source="train options")
            options.update(train)
        if net:
            options["net"] = {**self.train.net, **net}
            check_net_options(options["net"], "the net options")
        if trainer:
            options["trainer"] = {**self.train.trainer, **trainer}
        if options:
            changes["train"] = dataclasses.replace(self.train, **options)
        return dataclasses.replace(self, **changes)

    def train_config(self) -> TrainConfig:
        """What :func:`pairvo.models.train.fit` is given: ``train`` with the net options over the defaults
        that point into the pair columns (:func:`pairvo.models.feature_spec.default_net_config`)."""
        return dataclasses.replace(
            self.train, net={**default_net_config(), **to_plain(self.train.net)}, trainer=to_plain(self.train.trainer)
        )

    def resolved(self) -> dict[str, Any]:
        """JSON- and YAML-ready mapping of the config (without ``source``): what a run records."""
        plain = to_plain(self)
        plain.pop("source")
        return plain


def check_net_options(net: Mapping[str, Any], source: str | None = None) -> None:
    """ConfigError for a MotionNet option that does not exist (naming the closest), has the wrong
    type or is out of range, as :func:`pairvo.core.config.build` says it for any config: the options
    over the defaults, built into a :class:`~pairvo.models.net_config.MotionNetConfig` for this
    dataset's columns. ``source``: where they came from (a file; ``--net KEY=VALUE``)."""
    for key in DATASET_NET_KEYS:
        if key in net:
            raise ConfigError(
                f"{where(net, key, source)}: net.{key} is set from the feature dataset's columns, not an option"
            )
    sizes = {"token_dim": len(TOKEN_FEATURES), "pair_dim": len(PAIR_FEATURES)}
    located = Located(
        {**default_net_config(), **net, **sizes},
        getattr(net, "source", None) or source,
        getattr(net, "lines", {}),
        getattr(net, "line", None),
    )
    build(MotionNetConfig, located, what="net")


def scenario_config_path(scenario: str | os.PathLike) -> Path:
    """A scenario name (``configs/scenarios/<name>.yaml``, ``$PAIRVO_CONFIGS`` first) or a YAML path → the file."""
    return configs.config_path("scenarios", scenario, what="scenario")


def scenario_config(data: Mapping[str, Any], source: str | None = None) -> ScenarioConfig:
    """A scenario config's mapping (a :class:`~pairvo.core.config.Located` one from its file) → ScenarioConfig."""
    source = getattr(data, "source", None) or source
    for key in REQUIRED_KEYS:
        if key not in data:
            raise InputError(source, f"missing key {key!r}", line=getattr(data, "line", None))
    check_keys(
        data,
        [f.name for f in dataclasses.fields(ScenarioConfig) if f.name not in ("source",)] + ["net", "trainer"],
        "the scenario config",
        source,
    )
    train = data["train"]
    if not isinstance(train, Mapping):
        raise ConfigError(f"{source}: train must be a mapping of training options, got {type(train).__name__}")
    for key in ("net", "trainer"):
        if key in train:
            raise ConfigError(
                f"{where(train, key, source)}: {key}: is a top-level section of the scenario config, not a train option"
            )
    check_keys(train, TRAIN_KEYS, "train", source)
    sections = {k: data.get(k) or {} for k in ("net", "trainer")}
    for key, value in sections.items():
        if not isinstance(value, Mapping):
            raise ConfigError(f"{source}: {key} must be a mapping of options, got {type(value).__name__}")
    check_net_options(sections["net"], source)
    lines = getattr(train, "lines", {})
    train = Located({**train, **sections}, source, lines, getattr(train, "line", None))
    rest = Located(
        {k: v for k, v in data.items() if k not in ("net", "trainer")},
        source,
        getattr(data, "lines", {}),
        getattr(data, "line", None),
    )
    rest["train"] = train
    return dataclasses.replace(build(ScenarioConfig, rest, source), source=source)


def load_scenario_config(scenario: str | os.PathLike) -> ScenarioConfig:
    """``configs/scenarios/<name>.yaml`` (``open_road``, ``park``, ``night``, ``all``) or a YAML path → its config."""
    path = scenario_config_path(scenario)
    return scenario_config(configs.load_yaml(path), str(path))
