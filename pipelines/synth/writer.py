"""One synthetic sequence from seed to folder: trajectory, scene, frames, truth, atomically written.

Layout (KITTI odometry, so :class:`~pairvo.pipelines.readers.KittiReader` reads it)::

    NN/image_0/000000.png    8-bit grayscale
    NN/depth/000000.png      uint16, z in metres × 256, 0 = no geometry (sky)
    NN/object_id/000000.png  uint16, 0 = static world, k > 0 = moving object k
    NN/calib.txt  NN/times.txt  NN/poses.txt  NN/scene.json

``poses.txt`` holds the camera's poses (mount pitch and roll included), the first the identity;
``scene.json`` records the sequence's drawn mount under ``camera_mount`` (height_m, pitch_deg, roll_deg)
and, with the photometry's lighting draw on (``dusk_range``), its drawn lighting under ``lighting``
(dusk_level, ambient, sky, gain: the values its frames were rendered with).

A *paired night* sequence (:attr:`SequenceTask.paired_day` set) drives a day scenario's sequence: its
scene seed is the day sequence's (drawn from the day scenario's name), so trajectory, times, camera mount,
textures, static layout and traffic are the day sequence's; only the photometry differs (plus the street
lamps the night photometry places: see :func:`pairvo.pipelines.synth.presets.paired_night_config`). Its
``scene.json`` carries ``paired_with`` (the day sequence's scenario, split, sequence, scene seed and
fingerprint).

The sequence is written into a temporary sibling of its final place (``.NN.tmp-xxxx``,
:func:`pairvo.core.atomic.atomic_dir`) and renamed when complete; ``scene.json`` (with the fingerprint) is
the last file written.
"""

from __future__ import annotations

import json
import logging
import os
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pairvo.core.atomic import atomic_dir
from pairvo.core.config import fingerprint
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.trajectory_io import write_kitti

from ..readers import CameraIntrinsics
from .config import GENERATOR_VERSION, CameraMount, LightingLevel, PhotometryConfig, Split, SynthConfig
from .photometry import expose, lens_blur, motion_blur
from .readback import RenderOutput
from .renderer import Renderer
from .scene import Scene
from .textures import make_textures
from .trajectory import TrajectoryWindow, make_trajectory, mount_camera
from .truth import encode_depth, static_flow

logger = logging.getLogger("pairvo.synth")

#: zlib level of the written PNGs: level 1 is ~3x cheaper than 6 and only ~10 % larger here
PNG_ZLIB_LEVEL = 1


@dataclass(frozen=True)
class SequenceTask:
    """Everything a worker needs to render sequence ``index`` (picklable)."""

    conf: SynthConfig
    split: Split
    index: int
    seed: int
    frames: int
    split_dir: str
    overwrite: bool = False
    threads: int | None = None
    moving: bool = True  # False renders the same sequence without its moving objects (tests)
    #: a paired night: the day scenario's config whose sequence ``index`` this one drives (its scene seed,
    #: so its route, timing, mount, layout and traffic); ``conf`` then differs from it in photometry only
    paired_day: SynthConfig | None = None

    @property
    def route_scenario(self) -> str:
        """The scenario name the scene seed is drawn from: the day scenario's for a paired night."""
        return self.paired_day.scenario if self.paired_day is not None else self.conf.scenario

    def day_task(self) -> SequenceTask:
        """The day sequence a paired night drives (same split, index, seed, frames, moving objects)."""
        if self.paired_day is None:
            raise ValueError("not a paired sequence")
        return SequenceTask(
            self.paired_day, self.split, self.index, self.seed, self.frames, self.split_dir, moving=self.moving
        )

    @property
    def name(self) -> str:
        return f"{self.index:02d}"

    @property
    def final_dir(self) -> Path:
        return Path(self.split_dir) / self.name


def scene_seed(seed: int, scenario: str, split: Split, index: int) -> int:
    """Seed of one sequence's scene. Different splits can never share one: seed ≡ split (mod 3)."""
    code = sum(ord(c) * 31**k for k, c in enumerate(scenario)) % (2**31)
    state = np.random.SeedSequence([int(seed), code, int(index)]).generate_state(1, np.uint32)[0]
    return int(state % (2**28)) * 3 + list(Split).index(split)


def sequence_fingerprint(task: SequenceTask) -> str:
    """16 hex digits over the config's fingerprint, the split, index, seed, frame count and moving
    objects (and, for a paired night, its day sequence's fingerprint): what keys a finished folder."""
    parts: list[object] = [task.conf.fingerprint(), task.split.value, task.index, task.seed, task.frames, task.moving]
    if task.paired_day is not None:  # only then: the fingerprints of unpaired sequences stay as they were
        parts.append({"paired_day": sequence_fingerprint(task.day_task())})
    return fingerprint(parts, digits=16)


def existing_state(task: SequenceTask) -> str:
    """ "missing", "same" (complete, same fingerprint) or "different" for the final folder."""
    final = task.final_dir
    if not final.exists():
        return "missing"
    try:
        meta = json.loads((final / "scene.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "different"
    return "same" if meta.get("fingerprint") == sequence_fingerprint(task) else "different"


def calib_text(conf: SynthConfig) -> str:
    K = conf.camera.intrinsics()
    P = np.array([[K.fx, 0, K.cx, 0], [0, K.fy, K.cy, 0], [0, 0, 1, 0]], dtype=np.float64)
    row = " ".join(f"{x:.12e}" for x in P.ravel())
    return f"P0: {row}\n"


def encode_png(img: np.ndarray, huffman_only: bool = False) -> bytes:
    """A grayscale PNG of ``img`` (H, W) uint8 or uint16: every row "Sub"-filtered, zlib level 1.

    Lossless (any PNG reader gives ``img`` back) in about half the time of cv2.imwrite at the
    same zlib level: libpng there tries every filter on every row, which costs more than the
    compression, while one fixed filter suits these images (smooth renders, piecewise-constant
    depth and ids) and files come out no larger. ``huffman_only`` skips zlib's string matching:
    faster and ~12 % smaller for noisy camera images (worse for depth and ids).
    """
    if img.ndim != 2 or img.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"encode_png: expected a (H, W) uint8 or uint16 array, got {img.dtype} {img.shape}")
    H, W = img.shape
    bpp = img.dtype.itemsize
    raw = img.astype(">u2").view(np.uint8).reshape(H, W * 2) if bpp == 2 else img
    rows = np.empty((H, W * bpp + 1), np.uint8)
    rows[:, 0] = 1  # filter type Sub: each byte minus the byte one pixel to the left (mod 256)
    rows[:, 1 : 1 + bpp] = raw[:, :bpp]
    np.subtract(raw[:, bpp:], raw[:, :-bpp], out=rows[:, 1 + bpp :])

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", W, H, 8 * bpp, 0, 0, 0, 0)  # grayscale, no interlace
    z = zlib.compressobj(
        PNG_ZLIB_LEVEL, zlib.DEFLATED, 15, 9, zlib.Z_HUFFMAN_ONLY if huffman_only else zlib.Z_DEFAULT_STRATEGY
    )
    data = z.compress(rows.tobytes()) + z.flush()
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", data) + chunk(b"IEND", b"")


def _write_png(path: Path, img: np.ndarray, huffman_only: bool = False) -> None:
    path.write_bytes(encode_png(img, huffman_only))


def develop(
    out: RenderOutput, ph: PhotometryConfig, K: CameraIntrinsics, poses: np.ndarray, i: int, sseed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame ``i`` as written: (image (H, W) uint8, depth (H, W) uint16, object ids (H, W) uint16).

    Lens blur, motion blur along the static flow to the previous pose (``poses`` (N, 4, 4)),
    sensor noise from a generator seeded by (scene seed, frame), tone curve.
    """
    radiance, ids = lens_blur(out.radiance, out.object_id, ph.psf_sigma)
    if ph.motion_blur > 0 and i > 0:
        # the flow every other pixel: a blur along it needs no more (and it was a third of a night frame)
        flow = static_flow(out.depth, K, poses[i], poses[i - 1], precise=False, step=2)
        radiance = motion_blur(radiance, flow, ph.motion_blur)
    img = expose(radiance, ph, np.random.default_rng([sseed, 31, i]))
    return img, encode_depth(out.depth), ids


def _write_sequence_files(tmp: Path, conf: SynthConfig, times: np.ndarray, poses: np.ndarray) -> None:
    """Create the frame folders (image_0, depth, object_id) in ``tmp`` and write its ``calib.txt``,
    ``times.txt`` (``times`` (F,) s) and ``poses.txt`` (``poses`` (F, 4, 4)); returns None."""
    for sub in ("image_0", "depth", "object_id"):
        (tmp / sub).mkdir()
    (tmp / "calib.txt").write_text(calib_text(conf), encoding="utf-8")
    (tmp / "times.txt").write_text("".join(f"{t:.6e}\n" for t in times), encoding="utf-8")
    write_kitti(tmp / "poses.txt", poses)


def _scene_meta(
    task: SequenceTask,
    sseed: int,
    K: CameraIntrinsics,
    mount: CameraMount,
    traj: TrajectoryWindow,
    scene: Scene,
    lighting: LightingLevel | None,
    lamp_spacing: float,
) -> dict:
    """The content of ``scene.json`` of ``task``'s sequence (scene seed ``sseed``): its camera, mount,
    trajectory, moving objects, depth encoding, fingerprint and config, plus its drawn ``lighting``
    (when drawn) and, for a paired night, the day sequence it drives (``paired_with``)."""
    conf, cam = task.conf, task.conf.camera
    meta = {
        "scenario": conf.scenario,
        "split": task.split.value,
        "sequence": task.name,
        "seed": task.seed,
        "scene_seed": sseed,
        "frames": task.frames,
        "camera": {**K.to_dict(), "height_m": mount.height_m, "fps": cam.fps},
        "camera_mount": mount.to_dict(),
        "trajectory": {"source": traj.source, **traj.info},
        "moving_objects": [
            {"id": o.oid, "kind": o.kind, "speed": o.speed, "lateral_offset": o.d}
            | ({"crossing_at_m": o.s0} if o.crossing else {})
            for o in (scene.moving if task.moving else [])
        ],
        "depth": {"png": "uint16", "scale": 256.0, "unit": "m", "kind": "z (camera axis)", "none": 0},
        "generator_version": GENERATOR_VERSION,
        "fingerprint": sequence_fingerprint(task),
        "synthetic": True,
        "config": conf.to_dict(),
    }
    if lighting is not None:  # only then: scene.json of a fixed lighting stays as it was
        meta["lighting"] = lighting.to_dict()
    if task.paired_day is not None:
        meta["paired_with"] = {
            "scenario": task.paired_day.scenario,
            "split": task.split.value,
            "sequence": task.name,
            "scene_seed": sseed,
            "fingerprint": sequence_fingerprint(task.day_task()),
            # the day sequence's folder relative to this one (both under the same output root)
            "folder": f"../../../{task.paired_day.scenario}/{task.split.value}/{task.name}",
            "same": ["trajectory", "times", "camera_mount", "scene_layout", "moving_objects"],
            "differs": "photometry" + (" (+ street lamps)" if lamp_spacing > 0 else ""),
        }
    return meta


def render_sequence(
    task: SequenceTask, library: dict[str, np.ndarray] | None, progress: Callable[[int], None] | None = None
) -> Path:
    """Render and write one sequence; returns its final folder. Skips a complete identical one."""
    state = existing_state(task)
    if state == "same" and not task.overwrite:
        logger.info("%s exists with the same fingerprint, skipped", task.final_dir)
        if progress:
            progress(task.frames)
        return task.final_dir
    if state == "different" and not task.overwrite:
        raise ConfigError(f"{task.final_dir} exists with a different configuration; use --overwrite to replace it")
    conf, cam = task.conf, task.conf.camera
    renderer = None
    try:
        # a temporary sibling, renamed onto the final folder when complete (an --overwrite's old one is
        # replaced whole); removed on any error, Ctrl-C or SIGTERM
        with atomic_dir(task.final_dir) as tmp:
            sseed = scene_seed(task.seed, task.route_scenario, task.split, task.index)
            rng = np.random.default_rng([sseed, 5])
            motion = conf.trajectory.draw_motion(sseed)
            traj = make_trajectory(task.frames, task.split, conf.trajectory, cam.fps, rng, library, motion)
            # the camera's own mount: the scene's ground lies mount.height_m below the body's path, and the
            # camera is turned by the mount's pitch and roll on the body (rendered in the scene's world,
            # written rebased to the first camera)
            mount = cam.draw_mount(sseed)
            world_poses, poses = mount_camera(traj.poses, mount.rotation)
            # the sequence's own lighting level (the preset's fixed values with the draw off)
            lighting = conf.photometry.draw_lighting(sseed)
            ph = conf.photometry.lit(lighting)
            lamp_spacing = ph.lamp_spacing if ph.lighting.value == "night" else 0.0
            scene = Scene(
                traj.poses,
                conf.scene,
                mount.height_m,
                sseed,
                cam.fps,
                lamp_spacing,
                ph.lamp_height,
                traj.road_normals,
                traj.bank,
                traj.info.get("stands"),
            )
            K = cam.intrinsics()
            times = np.arange(task.frames) / cam.fps
            _write_sequence_files(tmp, conf, times, poses)
            textures = make_textures(sseed, conf.scene.asphalt_albedo, conf.scene.asphalt_contrast)
            renderer = Renderer(cam, ph, textures, threads=task.threads, mount=mount)
            renderer.set_ground(scene)
            for i in range(task.frames):
                out = renderer.render(scene, world_poses[i], float(times[i]), moving=task.moving)
                img, depth, ids = develop(out, ph, K, poses, i, sseed)
                _write_png(tmp / "image_0" / f"{i:06d}.png", img, huffman_only=True)
                _write_png(tmp / "depth" / f"{i:06d}.png", depth)
                _write_png(tmp / "object_id" / f"{i:06d}.png", ids)
                if progress:
                    progress(1)
            meta = _scene_meta(task, sseed, K, mount, traj, scene, lighting, lamp_spacing)
            (tmp / "scene.json").write_text(json.dumps(meta, indent=1, sort_keys=True), encoding="utf-8")
        return task.final_dir
    finally:
        if renderer is not None:
            renderer.release()


def check_writable(folder: Path) -> Path:
    """Create ``folder`` (and parents) or raise one InputError saying why it cannot be written."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(folder, "cannot create the output folder: a parent is a file, not a folder") from None
    except PermissionError:
        raise InputError(folder, "cannot create the output folder: permission denied") from None
    if not folder.is_dir():
        raise InputError(folder, "output path exists and is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(folder, "output folder is not writable (permission denied)")
    return folder


__all__ = ["SequenceTask", "check_writable", "existing_state", "render_sequence", "scene_seed", "sequence_fingerprint"]
