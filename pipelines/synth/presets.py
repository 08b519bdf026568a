"""The renderer's presets (``configs/synth/<scenario>.yaml``) → a validated :class:`~.config.SynthConfig`,
and the paired-night configuration built from two of them.

A preset is read through :func:`configs.load_yaml` and built with :func:`pairvo.core.config.build`, so an
unknown section or key, a value of the wrong type or out of its declared range fails with ``file:line``
(and the closest valid name); so do the checks across fields (:meth:`~.config.SynthConfig.validate`),
at the line of the key they name. Numbers are taken as their field's type, as the renderer has always
read them: a YAML ``2`` for a float field is ``2.0``, ``3.0`` for an integer field is ``3`` (``3.5`` is
refused), lists of lists are tuples of tuples.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pairvo import configs
from pairvo.core.config import Located, build, closest, locate, where
from pairvo.core.errors import ConfigError, FieldError, InputError
from pairvo.core.inputs import Expect, check_input
from pairvo.core.scenarios import Scenario

from .config import CameraConfig, Lighting, PhotometryConfig, SceneConfig, SynthConfig, TrajectoryConfig

#: a preset's sections and the dataclass each is read into
SECTIONS = {
    "camera": CameraConfig,
    "trajectory": TrajectoryConfig,
    "scene": SceneConfig,
    "photometry": PhotometryConfig,
}
#: suffix of a paired night's scenario name: ``open_road`` -> ``open_road_night`` (its own output folder)
PAIRED_NIGHT_SUFFIX = "_night"


def _floats(cls: type, data: Any, source: str | None) -> Any:
    """A section's mapping with each integer given for a float field as that float, as the renderer
    has always read its numbers (``scene.json`` and the fingerprint record ``2.0``, not ``2``); file
    and lines kept. Every check is :func:`pairvo.core.config.build`'s."""
    if not isinstance(data, Mapping):
        return data
    defaults, fields = cls(), {f.name for f in dataclasses.fields(cls)}
    out = Located(
        data, getattr(data, "source", None) or source, getattr(data, "lines", None), getattr(data, "line", None)
    )
    for key, value in data.items():
        if key in fields and type(getattr(defaults, key)) is float and type(value) is int:
            out[key] = float(value)
    return out


def synth_config(data: Mapping[str, Any], scenario: str | None = None, source: str | None = None) -> SynthConfig:
    """Build and validate a :class:`SynthConfig` from a (YAML) mapping; ``scenario`` names it
    (default: the mapping's ``scenario`` key, else "custom")."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source or '<config>'}: a renderer config must be a mapping, got {type(data).__name__}")
    source = getattr(data, "source", None) or source
    name = scenario or data.get("scenario") or "custom"
    top = Located({}, source, getattr(data, "lines", None), getattr(data, "line", None))
    for key, value in data.items():
        if key == "scenario" or (key in SECTIONS and value is None):  # an empty section keeps its defaults
            continue
        top[key] = _floats(SECTIONS[key], value, source) if key in SECTIONS else value
    top["scenario"] = str(name)
    conf = build(SynthConfig, top, source)
    try:
        conf.validate()
    except FieldError as exc:  # the checks across fields: at the line of the key they name
        raise ConfigError(f"{locate(top, exc.key, source)}: {exc}") from None
    return conf


def preset_path(scenario: Scenario, preset_dir: str | os.PathLike | None = None) -> Path:
    """The preset file of ``scenario``: in ``preset_dir`` when given, else ``configs/synth/``
    (``$PAIRVO_CONFIGS/synth/`` first)."""
    if preset_dir is None:
        return configs.config_path("synth", scenario.value)
    folder = check_input(preset_dir, Expect.FOLDER, "the preset folder (--preset-dir)")
    path = folder / f"{scenario.value}.yaml"
    if not path.is_file():
        raise InputError(path, "scenario preset not found")
    return path


def load_synth_preset(
    scenario: str | Scenario,
    preset_dir: str | os.PathLike | None = None,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
) -> SynthConfig:
    """The named scenario preset ``configs/synth/<scenario>.yaml``, with optional section overrides.

    ``overrides`` is ``{"camera": {...}, ...}``, merged key by key into the preset; their own types and
    ranges are checked first, so an error names their file and line (a case file's, a chain config's).
    """
    try:
        scenario = Scenario(scenario)
    except ValueError:
        known = [s.value for s in Scenario]
        raise ConfigError(
            f"unknown scenario {scenario!r}{closest(str(scenario), known)}, expected one of: {', '.join(known)}"
        ) from None
    data = configs.load_yaml(preset_path(scenario, preset_dir))
    for section, values in (overrides or {}).items():
        if section in SECTIONS and isinstance(values, Mapping):  # their own types and ranges, at their lines
            build(SECTIONS[section], _floats(SECTIONS[section], values, None), what=section)
        base = data.get(section) or {}
        data[section] = Located(
            {**base, **values},
            data.source,
            getattr(base, "lines", None),
            getattr(base, "line", None) or data.lines.get(section),
        )
    return synth_config(data, scenario.value)


def load_cases(path: str | os.PathLike) -> dict[str, SynthConfig]:
    """The named cases of an overlay file (``configs/synth/motion_tests.yaml``): ``{name: {base: <scenario>,
    <section>: {...}, ...}}``, each the ``base`` preset with its sections' keys merged in, named ``name`` (its
    own output folder and scene seeds). Every case is validated; an error names the file and line, and the case."""
    data: Any = configs.load_yaml(Path(path))
    known = {s.value for s in Scenario}
    cases = {}
    for name, case in data.items():
        if not isinstance(case, Mapping) or "base" not in case:
            raise ConfigError(f"{where(data, name, data.source)}: case {name!r} must be a mapping with a base scenario")
        if name in known:
            raise ConfigError(f"{where(data, name, data.source)}: case {name!r} is a scenario's name; choose another")
        overrides = {k: v for k, v in case.items() if k != "base"}
        try:
            conf = load_synth_preset(case["base"], overrides=overrides)
        except ConfigError as exc:  # it names its file and line (the case's own, or its base preset's)
            raise ConfigError(f"{exc} (case {name} of {path})") from None
        cases[str(name)] = dataclasses.replace(conf, scenario=str(name))
    return cases


def paired_night_config(
    day: SynthConfig | str,
    night: SynthConfig | str = "night",
    preset_dir: str | os.PathLike | None = None,
    lamps: bool = True,
) -> SynthConfig:
    """The configuration of ``day``'s paired night: ``day``'s camera, trajectory and scene sections with
    ``night``'s photometry (the night preset's by default), named ``<day>_night``.

    Rendered with :func:`pairvo.pipelines.synth.sequences.synthesize_paired_night`, each sequence drives the day
    sequence of the same split, index and seed: the same scene seed, so the same trajectory (poses and
    times), camera mount, textures, static layout and traffic; only the lighting differs. The night
    photometry's street lamps (a pole with an emissive head every ``lamp_spacing`` m along the right
    kerb, placed from the path without a random draw) are added as the night's light sources: nothing
    else of the day layout moves. ``lamps=False`` leaves them out (headlights only: exactly the day's
    geometry). With the night photometry's lighting draw on (``dusk_range``) each paired night draws its
    dusk level from that same scene seed.
    """
    if not isinstance(day, SynthConfig):
        day = load_synth_preset(day, preset_dir)
    if not isinstance(night, SynthConfig):
        night = load_synth_preset(night, preset_dir)
    ph = night.photometry
    if ph.lighting is not Lighting.NIGHT:
        raise ConfigError(
            f"paired night: the photometry of {night.scenario!r} is not night lighting (lighting: {ph.lighting.value})"
        )
    if day.photometry.lighting is Lighting.NIGHT:
        raise ConfigError(f"paired night: {day.scenario!r} is already a night scenario; pair a day scenario")
    if not lamps:
        ph = dataclasses.replace(ph, lamp_spacing=0.0)
    conf = dataclasses.replace(day, scenario=day.scenario + PAIRED_NIGHT_SUFFIX, photometry=ph)
    conf.validate()
    return conf
