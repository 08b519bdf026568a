"""Sequences written by the renderer (``synthetic:``): the KITTI layout plus ``scene.json``."""

from __future__ import annotations

import json
import os
from pathlib import Path

from core.errors import InputError

from .kitti import KittiReader


class SyntheticReader(KittiReader):
    """A rendered sequence folder (``pipelines.synth.writer``): read as KITTI, and its ``scene.json``
    gives what only a renderer knows, such as the camera's height above the road.

    ``scene.json`` is read once, at construction; a sequence without one reads like plain KITTI
    (:attr:`camera_height` is then None).
    """

    kind = "synthetic"

    def __init__(self, path: str | os.PathLike, sequence: str | int | None = None):
        super().__init__(path, sequence)
        self.scene_path = self.root / "scene.json"
        self.scene: dict = {}
        if self.scene_path.is_file():
            try:
                self.scene = json.loads(self.scene_path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise InputError(self.scene_path, f"unreadable scene.json: {exc}") from None
            if not isinstance(self.scene, dict):
                raise InputError(self.scene_path, "scene.json is not a JSON object")

    def input_files(self) -> list[Path | None]:
        # the renderer's ground truth (depth, object ids: the static-scene flags) is input too
        truth = [p for sub in ("depth", "object_id") for p in (self.root / sub, *sorted((self.root / sub).glob("*")))]
        return [*super().input_files(), self.scene_path, *truth]

    @property
    def camera_height(self) -> float | None:
        """The sequence's drawn camera height (``camera_mount.height_m``); for sequences rendered
        before mounts were drawn, the fixed ``camera.height_m``; else None."""
        for section in ("camera_mount", "camera"):
            value = (self.scene.get(section) or {}).get("height_m")
            if value is not None:
                try:
                    h = float(value)
                except (TypeError, ValueError):
                    raise InputError(self.scene_path, f"{section}.height_m is not a number: {value!r}") from None
                if not h > 0 or h == float("inf"):
                    raise InputError(self.scene_path, f"{section}.height_m must be a positive number, got {value!r}")
                return h
        return None
