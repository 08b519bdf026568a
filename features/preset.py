"""An extraction preset (``configs/extract/<name>.yaml`` or a YAML file) → (FeatureConfig, chunk size).

A preset is a :class:`pairvo.features.pair.FeatureConfig` (every section but ``job:``) plus the job's
own options (:class:`JobOptions`): the chunk size, which the features fingerprint covers. Both
are checked when the file is read: unknown keys fail with ``file:line`` and the closest valid key.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Annotated

from pairvo import configs
from pairvo.core.config import Range, build, check_ranges
from pairvo.features.pair import FeatureConfig

#: frames per chunk (a task of the job) for a preset without ``job.chunk_frames``
DEFAULT_CHUNK = 200


@dataclass(frozen=True)
class JobOptions:
    """A preset's ``job:`` section: how extract-features cuts a sequence into tasks."""

    chunk_frames: Annotated[int, Range(ge=1)] = DEFAULT_CHUNK  # frames per task; consecutive chunks share one frame

    def __post_init__(self) -> None:
        check_ranges(self)
        object.__setattr__(self, "chunk_frames", int(self.chunk_frames))


def load_feature_preset(preset: str | os.PathLike) -> tuple[FeatureConfig, int]:
    """A preset name (``configs/extract/<name>.yaml``) or a YAML path → (config, chunk_frames)."""
    data = configs.load_yaml(configs.config_path("extract", preset, what="preset"))
    assert data.source is not None  # load_yaml names the file it read
    job = build(JobOptions, data.get("job"), data.source, what="job")
    return FeatureConfig.from_dict(data, data.source), job.chunk_frames
