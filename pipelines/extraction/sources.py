"""What an extraction reads: ``kind:PATH`` sources (:class:`Source`, from the command line or a job
file) expanded into the sequences they hold (:class:`SequenceJob`), every one checked up front."""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pairvo import configs
from pairvo.core.config import check_keys
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.inputs import Expect, check_input
from pairvo.pipelines.common.input_options import BAG_KEYS, FOLDER_ONLY, INTRINSICS_KEYS
from pairvo.pipelines.readers import (
    SequenceReader,
    SourceKind,
    SyntheticReader,
    distortion_values,
    open_input,
    open_sequence,
    parse_spec,
    split_source,
)

#: what a ``video:``, ``folder:`` or ``bag:`` source may say about how to read it: the keyword arguments
#: of :func:`pairvo.pipelines.readers.open_input` (intrinsics, timestamps, ground truth, a bag's image
#: topic), in a job file too
READ_OPTIONS = (*INTRINSICS_KEYS, "times", "fps", "poses", "pose_format", "topic")
#: the read options a source of each kind takes (a kitti: or tum: folder: a camera; a bag: a camera and a topic;
#: the others none)
KIND_OPTIONS: dict[SourceKind, tuple[str, ...]] = {
    SourceKind.FOLDER: tuple(k for k in READ_OPTIONS if k != "topic"),
    SourceKind.VIDEO: tuple(k for k in READ_OPTIONS if k not in (*FOLDER_ONLY, "topic")),
    SourceKind.KITTI: INTRINSICS_KEYS,
    SourceKind.TUM: INTRINSICS_KEYS,
    SourceKind.BAG: BAG_KEYS,
}
#: the options that name files (made absolute, so a worker in another folder reads the same)
_PATH_OPTIONS = ("calib", "times", "poses")


@dataclass(frozen=True)
class Source:
    """One ``kind:PATH`` source with its scenario, (optional) split and, for a video or an image
    folder, how to read it (``options``: :data:`READ_OPTIONS`)."""

    spec: str
    scenario: str
    split: str | None = None
    options: dict[str, Any] = field(default_factory=dict)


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
    options: dict[str, Any] = field(default_factory=dict)
    #: what the reader said about its input, repeated when the job ends (a video that ended early)
    notices: tuple[str, ...] = ()
    #: where the intrinsics came from, what was undone for them (SequenceReader.intrinsics_from)
    intrinsics_from: str | None = None


def open_job(job: SequenceJob) -> SequenceReader:
    """The reader of one sequence to extract, opened as :func:`resolve_sources` opened it."""
    return open_input(job.spec, **job.options)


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
        refused = sorted(k for k in src.options if k not in KIND_OPTIONS.get(kind, ()))
        if "topic" in refused:
            raise ConfigError(f"source {src.spec!r}: topic is for bag: sources (ROS bags)")
        if refused and kind is SourceKind.BAG:
            raise ConfigError(
                f"source {src.spec!r}: {', '.join(refused)} are for video: and folder: sources; "
                "bag: sources take a topic and a camera (calib, or fx fy cx cy [dist]) and bring their own "
                "timestamps"
            )
        if refused and kind in (SourceKind.TUM, SourceKind.KITTI):
            raise ConfigError(
                f"source {src.spec!r}: {', '.join(refused)} are for video: and folder: sources; "
                f"{kind.value}: sources take a camera (calib, or fx fy cx cy [dist]) and bring their own timestamps "
                "and ground truth"
            )
        if refused:
            raise ConfigError(
                f"source {src.spec!r}: {', '.join(refused)} are for video: and folder: sources; "
                f"{kind.value}: sources bring their own calibration, timestamps and ground truth"
            )
        if kind is SourceKind.SYNTHETIC:
            for d in _synthetic_dirs(path):
                reader = open_sequence(f"synthetic:{d}")
                assert isinstance(reader, SyntheticReader)  # what synthetic: opens
                scene = reader.scene  # read and checked by the reader (pairvo.pipelines.readers.synthetic.read_scene)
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
                        notices=reader.notices,
                    )
                )
        else:
            if not src.scenario:
                raise ConfigError(f"source {src.spec!r} needs a scenario name")
            options: dict[str, Any] = {
                k: str(Path(v).resolve()) if k in _PATH_OPTIONS else v for k, v in src.options.items()
            }
            spec = f"{kind.value}:{path.resolve()}"
            reader = open_input(spec, **options)
            jobs.append(
                SequenceJob(
                    spec,
                    src.scenario,
                    reader.name,
                    src.split,
                    False,
                    len(reader),
                    reader.intrinsics.to_dict(),
                    kind.value,
                    options,
                    reader.notices,
                    reader.intrinsics_from,
                )
            )
    for job in jobs:  # a single frame makes no pair: nothing to write, and no dataset to describe
        if job.n_frames < 2:
            raise InputError(
                split_source(job.spec)[1],
                f"{job.n_frames} frame(s): a sequence needs at least 2 frames (one pair) to extract",
            )
    keys = Counter((j.scenario, j.sequence) for j in jobs)
    dup = [k for k, c in keys.items() if c > 1]
    if dup:
        raise ConfigError(f"two sources map to the same scenario/sequence {dup[0]}")
    return jobs


def load_job_file(path: str | os.PathLike) -> tuple[list[Source], str | None]:
    """A job file ``{preset: sift, sources: [{source: kitti:PATH, scenario: x, split: y}, ...]}`` →
    (its sources, its preset or None). Unknown keys and a malformed entry name the file and line."""
    path = check_input(path, Expect.FILE, "job config file", missing="job config file does not exist")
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
        check_keys(s, ("source", "scenario", "split", *READ_OPTIONS), f"sources[{k}]", str(path))
        options = {key: _read_option(s, key, path) for key in READ_OPTIONS if s.get(key) is not None}
        spec = _text(s, "source", path, "KIND:PATH")
        out.append(Source(spec, str(s.get("scenario") or ""), _optional_str(s.get("split")), options))
    preset = data.get("preset")
    return out, None if preset is None else _text(data, "preset", path, "a preset name or a YAML path")


def _text(entry: Any, key: str, path: Path, what: str) -> str:
    """A job file's text value ``key`` (a source spec, a preset), or InputError naming the file
    and line: ``source: 5`` or ``preset: [sift]`` are no names (their str() was looked up)."""
    value = entry[key]
    if not isinstance(value, str):
        raise InputError(path, f"{key}: expected {what}, got {value!r}", line=getattr(entry, "lines", {}).get(key))
    return value


#: the numeric read options, and whether they must be > 0 (focal lengths, frame rate); ``dist`` is a list
_NUMERIC_OPTIONS = {"fx": True, "fy": True, "cx": False, "cy": False, "fps": True}


def _read_option(entry: Any, key: str, path: Path) -> Any:
    """A job file source's read option ``key``, checked: numbers finite (fx, fy, fps > 0), paths
    and the pose format strings; InputError naming the file and line."""
    value = entry[key]
    line = getattr(entry, "lines", {}).get(key)
    if key == "dist":  # [k1, k2, p1, p2(, k3)] or their text
        try:
            return tuple(float(v) for v in distortion_values(value, path, line))
        except InputError as exc:
            raise InputError(path, f"dist: {exc.what}", line=line) from None
    if key in _NUMERIC_OPTIONS:
        positive = _NUMERIC_OPTIONS[key]
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        if not ok or (positive and value <= 0):
            need = "a finite number > 0" if positive else "a finite number"
            raise InputError(path, f"{key}: expected {need}, got {value!r}", line=line)
        return float(value)
    if key == "topic" and not (isinstance(value, str) and value):
        raise InputError(path, f"topic: expected a topic name (/cam/image_raw), got {value!r}", line=line)
    if key == "pose_format" and value not in ("kitti", "tum"):
        raise InputError(path, f"pose_format: expected kitti or tum, got {value!r}", line=line)
    if not isinstance(value, str):
        raise InputError(path, f"{key}: expected a path, got {value!r}", line=line)
    return value


def _optional_str(value: Any) -> str | None:
    return None if value is None else str(value)
