"""What an extraction reads: ``kind:PATH`` sources (:class:`Source`, from the command line or a job
file) expanded into the sequences they hold (:class:`SequenceJob`), every one checked up front."""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import configs
from core.config import check_keys
from core.errors import ConfigError, InputError
from pipelines.readers import SourceKind, SyntheticReader, open_sequence, parse_spec


@dataclass(frozen=True)
class Source:
    """One ``kind:PATH`` source with its scenario and (optional) split."""

    spec: str
    scenario: str
    split: str | None = None


@dataclass(frozen=True)
class SequenceJob:
    """One sequence to extract: reader spec, partition keys, and its frame count."""

    spec: str
    scenario: str
    sequence: str
    split: str | None
    synthetic: bool
    n_frames: int
    intrinsics: dict
    kind: str
    #: what the reader said about its input, repeated when the job ends (a video that ended early)
    notices: tuple[str, ...] = ()


def _synthetic_dirs(path: Path) -> list[Path]:
    """Sequence folders (holding scene.json) at or below ``path``, sorted."""
    if (path / "scene.json").is_file():
        return [path]
    found = sorted(p.parent for p in path.rglob("scene.json"))
    if not found:
        raise InputError(path, "no scene.json found: expected a rendered sequence folder or a folder of them")
    return found


def resolve_sources(sources: Iterable[Source]) -> list[SequenceJob]:
    """Expand sources into sequences; a missing path or bad layout raises InputError now."""
    jobs: list[SequenceJob] = []
    for src in sources:
        kind, path = parse_spec(src.spec)
        if kind is SourceKind.SYNTHETIC:
            for d in _synthetic_dirs(path):
                reader = open_sequence(f"synthetic:{d}")
                assert isinstance(reader, SyntheticReader)  # what synthetic: opens
                scene = reader.scene  # read and checked by the reader (pipelines.readers.synthetic.read_scene)
                split = str(scene.get("split", src.split or "")) or None
                scenario = src.scenario or str(scene.get("scenario") or "")
                if not scenario:
                    raise InputError(d / "scene.json", "no scenario: give --scenario or a 'scenario' key")
                jobs.append(
                    SequenceJob(
                        f"synthetic:{d.resolve()}",
                        scenario,
                        f"{split}-{d.name}" if split else d.name,
                        split,
                        True,
                        len(reader),
                        reader.intrinsics.to_dict(),
                        kind.value,
                        reader.notices,
                    )
                )
        else:
            if not src.scenario:
                raise ConfigError(f"source {src.spec!r} needs a scenario name")
            reader = open_sequence(f"{kind.value}:{path.resolve()}")
            jobs.append(
                SequenceJob(
                    f"{kind.value}:{path.resolve()}",
                    src.scenario,
                    reader.name,
                    src.split,
                    False,
                    len(reader),
                    reader.intrinsics.to_dict(),
                    kind.value,
                    reader.notices,
                )
            )
    keys = Counter((j.scenario, j.sequence) for j in jobs)
    dup = [k for k, c in keys.items() if c > 1]
    if dup:
        raise ConfigError(f"two sources map to the same scenario/sequence {dup[0]}")
    return jobs


def load_job_file(path: str | os.PathLike) -> tuple[list[Source], str | None]:
    """A job file ``{preset: sift, sources: [{source: kitti:PATH, scenario: x, split: y}, ...]}`` →
    (its sources, its preset or None). Unknown keys and a malformed entry name the file and line."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "job config file does not exist")
    data = configs.load_yaml(path)
    check_keys(data, ("preset", "sources"), "the job file", str(path))
    if not isinstance(data.get("sources"), list):
        raise InputError(path, "expected a mapping with a 'sources:' list", line=data.lines.get("sources"))
    out = []
    for k, s in enumerate(data["sources"]):
        if not isinstance(s, dict) or "source" not in s:
            raise InputError(
                path,
                f"sources[{k}]: expected a mapping with 'source: KIND:PATH'",
                line=getattr(s, "line", None) or data.lines.get("sources"),
            )
        check_keys(s, ("source", "scenario", "split"), f"sources[{k}]", str(path))
        out.append(Source(str(s["source"]), str(s.get("scenario") or ""), _optional_str(s.get("split"))))
    preset = data.get("preset")
    return out, None if preset is None else str(preset)


def _optional_str(value: Any) -> str | None:
    return None if value is None else str(value)
