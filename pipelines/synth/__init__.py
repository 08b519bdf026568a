"""The scenario renderer: synthetic monocular sequences with exact 6-DoF and per-pixel truth.

Pieces: :mod:`.config` (every number) and :mod:`.presets` (the YAML presets that set them),
:mod:`.trajectory` (KITTI windows and a procedural generator), :mod:`.textures` and :mod:`.meshes`
(procedural look and geometry), :mod:`.scene` (the world along a path, built lazily),
:mod:`.renderer` (moderngl, EGL; with :mod:`.gl` and :mod:`.readback`), :mod:`.photometry` (sensor and
night effects), :mod:`.writer` (one sequence on disk) and :mod:`.truth` (reading depth and object ids
back, ground-truth flow).
"""

from .config import (
    GENERATOR_VERSION,
    CameraConfig,
    CameraMount,
    Layout,
    Lighting,
    LightingLevel,
    PhotometryConfig,
    SceneConfig,
    Split,
    SynthConfig,
    TrajectoryConfig,
    TrajectorySource,
)
from .presets import load_synth_preset, paired_night_config, synth_config
from .truth import DEPTH_SCALE, load_depth, load_object_ids, static_flow

__all__ = [
    "CameraConfig",
    "CameraMount",
    "DEPTH_SCALE",
    "GENERATOR_VERSION",
    "Layout",
    "Lighting",
    "LightingLevel",
    "PhotometryConfig",
    "SceneConfig",
    "Split",
    "SynthConfig",
    "TrajectoryConfig",
    "TrajectorySource",
    "synth_config",
    "load_depth",
    "load_object_ids",
    "load_synth_preset",
    "paired_night_config",
    "static_flow",
]
