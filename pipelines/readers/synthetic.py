"""Sequences written by the renderer (``synthetic:``): the KITTI layout plus ``scene.json``."""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path

import numpy as np

from pairvo.core.config import closest
from pairvo.core.errors import InputError

from .kitti import KittiReader

#: the top-level keys synthesize writes in scene.json (pairvo.pipelines.synth.writer, every version) and
#: the JSON type of each: any other key, or another type, is a damaged or foreign file
SCENE_KEYS: dict[str, tuple[type, ...]] = {
    "scenario": (str,),
    "split": (str,),
    "sequence": (str, int),
    "seed": (int,),
    "scene_seed": (int,),
    "frames": (int,),
    "camera": (dict,),
    "camera_mount": (dict,),
    "trajectory": (dict,),
    "moving_objects": (list,),
    "depth": (dict,),
    "generator_version": (str,),
    "fingerprint": (str,),
    "synthetic": (bool,),
    "config": (dict,),
    "lighting": (dict,),
    "paired_with": (dict,),
}
#: ``camera`` entries that must be numbers where present (``width``/``height`` whole ones)
CAMERA_NUMBERS = ("fx", "fy", "cx", "cy", "width", "height", "height_m", "fps")


def _line_of(text: str, key: str, start: int = 0) -> int | None:
    """The line of ``"key":`` in ``text``, for a message: from offset ``start`` on, the first (a key
    inside the object found there); from the top, the least indented (a top-level key, not the
    same name nested in ``config``, which sorts earlier)."""
    found = list(re.compile(rf'^([ \t]*)"{re.escape(key)}"\s*:', re.M).finditer(text, start))
    if not found:
        m = re.compile(rf'"{re.escape(key)}"\s*:').search(text, start)  # one-line JSON
        return None if m is None else text.count("\n", 0, m.start()) + 1
    m = found[0] if start else min(found, key=lambda f: len(f.group(1)))
    return text.count("\n", 0, m.start()) + 1


def _is(value: object, types: tuple[type, ...]) -> bool:
    if isinstance(value, bool) and bool not in types:  # JSON true is not a number
        return False
    return isinstance(value, types) or (float in types and isinstance(value, int))


def read_scene(path: Path) -> dict:
    """``scene.json`` → its object, checked: JSON syntax (with the line), only the keys synthesize
    writes, each of its type, and ``camera``'s entries numbers. InputError naming file:line."""
    try:
        text = path.read_text(encoding="utf-8")
        scene = json.loads(text)
    except UnicodeDecodeError:
        raise InputError(path, "scene.json is not UTF-8 text") from None
    except OSError as exc:  # permission denied, a folder named scene.json, …
        raise InputError(path, f"scene.json cannot be read: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise InputError(path, f"not valid JSON: {exc.msg} (column {exc.colno})", line=exc.lineno) from None
    if not isinstance(scene, dict):
        raise InputError(path, f"scene.json is not a JSON object (a {type(scene).__name__})", line=1)
    for key, value in scene.items():
        types = SCENE_KEYS.get(key)
        if types is None:
            raise InputError(
                path,
                f"unknown key {key!r}{closest(key, list(SCENE_KEYS))}: not a scene.json synthesize wrote "
                "(damaged or overwritten? render the sequence again)",
                line=_line_of(text, key),
            )
        if not _is(value, types):
            want = " or ".join(t.__name__ for t in types).replace("dict", "object").replace("str", "string")
            raise InputError(
                path, f"{key} must be a JSON {want}, got {json.dumps(value)[:40]}", line=_line_of(text, key)
            )
    camera = scene.get("camera") or {}
    start = text.find('"camera"')
    for key in CAMERA_NUMBERS:
        value = camera.get(key)
        whole = key in ("width", "height")
        if value is not None and not (_is(value, (int,) if whole else (float,)) and math.isfinite(value)):
            raise InputError(
                path,
                f"camera.{key} must be a {'whole ' if whole else ''}number, got {json.dumps(value)[:40]}",
                line=_line_of(text, key, max(start, 0)),
            )
    if isinstance(scene.get("frames"), int) and scene["frames"] < 0:
        raise InputError(path, f"frames must be >= 0, got {scene['frames']}", line=_line_of(text, "frames"))
    return scene


def check_scene_matches(scene: dict, path: Path, n_images: int, K: np.ndarray) -> None:
    """Refuse a ``scene.json`` that disagrees with the files beside it: its frame count with the
    images, its intrinsics with ``calib.txt``'s (``K``, (3, 3))."""
    text = path.read_text(encoding="utf-8")  # read_scene read it: only for the lines of a message
    frames = scene.get("frames")
    if frames is not None and frames != n_images:
        raise InputError(
            path, f"frames is {frames} but image_0/ holds {n_images} images", line=_line_of(text, "frames")
        )
    camera = scene.get("camera") or {}
    calib = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}
    for key, want in calib.items():
        got = camera.get(key)
        if got is not None and not math.isclose(float(got), float(want), rel_tol=1e-6, abs_tol=1e-6):
            raise InputError(
                path,
                f"camera.{key} is {got:g} but calib.txt gives {want:g}",
                line=_line_of(text, key, max(text.find('"camera"'), 0)),
            )


class SyntheticReader(KittiReader):
    """A rendered sequence folder (``pairvo.pipelines.synth.writer``): read as KITTI, and its ``scene.json``
    gives what only a renderer knows, such as the camera's height above the road.

    ``scene.json`` is read once, at construction; a sequence without one reads like plain KITTI
    (:attr:`camera_height_m` is then None).
    """

    kind = "synthetic"

    def __init__(self, path: str | os.PathLike, sequence: str | int | None = None):
        super().__init__(path, sequence)
        self.scene_path = self.root / "scene.json"
        self.scene: dict = {}
        if self.scene_path.is_file():
            self.scene = read_scene(self.scene_path)
            assert self._K is not None  # calib.txt is read: a rendered folder takes no other camera
            check_scene_matches(self.scene, self.scene_path, len(self._images), self._K)

    def input_files(self) -> list[Path | None]:
        # the renderer's ground truth (depth, object ids: the static-scene flags) is input too
        truth = [p for sub in ("depth", "object_id") for p in (self.root / sub, *sorted((self.root / sub).glob("*")))]
        return [*super().input_files(), self.scene_path, *truth]

    @property
    def camera_height_m(self) -> float | None:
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
