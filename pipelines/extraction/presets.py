"""Which preset extracted each sequence of a feature dataset, from its manifest, and the refusal of
a dataset whose sequences mix presets where a model needs one.

``extract-features --overwrite`` redoes only the sequences it is given, so a dataset can hold
sequences of two presets (the manifest records a fingerprint per sequence and each fingerprint's
config). A model is trained, and scored, on one preset's features: ``train-lstm`` (whatever its
``--preset``) and ``evaluate`` refuse a mix among the sequences they read, and ``extract-features``
warns when it makes one.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pairvo.core.errors import InputError
from pairvo.features.pair import FeatureConfig
from pairvo.features.pair_tables import MANIFEST, sequence_config


def preset_content(config: dict[str, Any] | None, source: str | os.PathLike = "<manifest>") -> str:
    """A preset's settings as one key: :meth:`~pairvo.features.pair.FeatureConfig.fingerprint` without the
    job's chunk size, the key :func:`pairvo.models.feature_spec.features_mismatch` compares a model by; two
    presets are the same when their settings are (a renamed copy of ``sift`` extracts ``sift``'s
    features). ``"null"`` for a sequence whose manifest records no preset."""
    if config is None:
        return "null"
    return FeatureConfig.from_dict(config, str(source)).fingerprint()


@dataclass
class PresetGroup:
    """The sequences (``scenario/sequence``) of one preset's settings, and that preset's name."""

    name: str
    sequences: list[str] = field(default_factory=list)

    def describe(self, limit: int = 3) -> str:
        shown = ", ".join(self.sequences[:limit]) + (
            f" and {len(self.sequences) - limit} more" if len(self.sequences) > limit else ""
        )
        return f"{shown} with preset {self.name!r}"


def preset_groups(
    manifest: dict[str, Any], features: str | os.PathLike, keep: Callable[[dict[str, Any]], bool] = lambda e: True
) -> dict[str, PresetGroup]:
    """The manifest's sequences that ``keep`` selects, grouped by their preset's settings
    (:func:`preset_content` → group), in manifest order."""
    source = Path(features) / MANIFEST
    groups: dict[str, PresetGroup] = {}
    for entry in manifest.get("sequences", []):
        if not keep(entry):
            continue
        config = sequence_config(manifest, entry)[1]
        group = groups.setdefault(preset_content(config, source), PresetGroup(str((config or {}).get("name"))))
        group.sequences.append(f"{entry.get('scenario')}/{entry.get('sequence')}")
    return groups


def describe_mix(groups: Iterable[PresetGroup]) -> str:
    """``park/train-00 with preset 'sift'; park/test-00 with preset 'orb'``."""
    return "; ".join(g.describe() for g in groups)


def refuse_mixed_presets(
    manifest: dict[str, Any], features: str | os.PathLike, scenarios: Iterable[str], splits: Iterable[str], what: str
) -> None:
    """InputError when the ``splits`` sequences of ``scenarios`` (what ``what``, e.g. "training",
    reads) were extracted with presets of different settings, naming the sequences and presets."""
    scenarios, splits = set(scenarios), set(splits)
    groups = preset_groups(manifest, features, lambda e: e.get("scenario") in scenarios and e.get("split") in splits)
    if len(groups) > 1:
        raise InputError(
            Path(features) / MANIFEST,
            f"the {what} sequences ({', '.join(sorted(splits))} of {', '.join(sorted(scenarios))}) mix presets: "
            f"{describe_mix(groups.values())}; a model needs one preset's features: re-extract the odd ones "
            f"with extract-features --overwrite --preset NAME --out {features}",
        )


def mix_after_extraction(
    manifest: dict[str, Any] | None,
    features: str | os.PathLike,
    config: FeatureConfig,
    redone: Iterable[tuple[str, str]],
) -> str | None:
    """What to warn about when an extraction with ``config`` (re)writes the sequences ``redone``
    (``(scenario, sequence)``) into a dataset whose other sequences were extracted with another
    preset: a line naming both (None when the dataset stays one preset's)."""
    if manifest is None:
        return None
    redone = set(redone)
    groups = preset_groups(manifest, features, lambda e: (e.get("scenario"), e.get("sequence")) not in redone)
    mine = preset_content(config.to_dict())
    others = [g for content, g in groups.items() if content != mine]
    if not others:
        return None
    return (
        f"{features} now mixes presets: this run writes {len(redone)} sequence(s) with preset {config.name!r}, "
        f"the dataset also holds {describe_mix(others)}; train-lstm and evaluate refuse sequences of two presets "
        f"together: re-extract those with --overwrite --preset {config.name}, or write this run to another --out"
    )


def used_features(manifest: dict[str, Any], names: Iterable[str]) -> tuple[str | None, dict[str, Any] | None]:
    """The fingerprint and preset config the sequences ``names`` (``scenario/sequence``, one preset:
    :func:`refuse_mixed_presets` ran) were extracted with: the dataset's latest when it is theirs,
    else the first one's; the dataset's latest for a manifest without per-sequence fingerprints."""
    wanted = set(names)
    used = [
        sequence_config(manifest, e)
        for e in manifest.get("sequences", [])
        if f"{e.get('scenario')}/{e.get('sequence')}" in wanted
    ]
    latest = sequence_config(manifest)
    return latest if not used or latest[0] in (fp for fp, _ in used) else used[0]
