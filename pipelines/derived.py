"""Derived test data from real frames: the real KITTI clip resized to the renderer's resolution,
and a *derived night* version of it (darkened, gain-noised, motion-blurred).

Reports label these "real" and "derived": the geometry and motion are real, the night
photometry of the derived set is simulated on top of real images.
"""
from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path

import cv2
import numpy as np

from .atomic import atomic_dir
from .readers import KittiReader, ResizedReader
from .trajectory_io import write_kitti


@dataclass(frozen=True)
class NightEffect:
    """Parameters of the derived-night photometry (applied in this order)."""

    gain: float = 0.22          # exposure: scene radiance scaled down (low light)
    gamma: float = 1.6          # crushed shadows: dark tones pushed further down
    blur_px: int = 5            # horizontal motion blur length (long exposure)
    read_noise: float = 2.0     # sensor read noise, grey levels (σ)
    shot_noise: float = 0.9     # gain (shot) noise: σ = shot_noise · sqrt(signal)
    black_level: float = 3.0    # grey levels subtracted before clipping

    def apply(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(H, W) uint8 → (H, W) uint8 night version."""
        x = (image.astype(np.float32) / 255.0) ** self.gamma * 255.0 * self.gain
        if self.blur_px > 1:
            kernel = np.full((1, self.blur_px), 1.0 / self.blur_px, np.float32)
            x = cv2.filter2D(x, -1, kernel, borderType=cv2.BORDER_REFLECT)
        noise = rng.normal(0.0, 1.0, x.shape).astype(np.float32)
        x = x + noise * np.sqrt(self.read_noise**2 + self.shot_noise**2 * np.maximum(x, 0))
        return np.clip(np.rint(x - self.black_level), 0, 255).astype(np.uint8)


def write_kitti_variant(src: str | os.PathLike, out: str | os.PathLike, scale: float = 0.5,
                        night: NightEffect | None = None, seed: int = 0, overwrite: bool = False) -> Path:
    """Write a resized (and optionally night) copy of a KITTI sequence in the KITTI layout.

    ``out`` gets ``image_0/``, ``calib.txt`` (P0 scaled), ``times.txt`` and ``poses.txt``; it is
    built in a temporary folder and renamed, so it either exists complete or not at all.
    """
    reader = ResizedReader(KittiReader(src), scale)
    out = Path(out)
    if out.exists() and not overwrite:
        return out
    with atomic_dir(out) as tmp:
        K = reader.intrinsics
        (tmp / "image_0").mkdir()
        rng = np.random.default_rng(seed)
        for i in range(len(reader)):
            img = reader.read_image(i)
            if night is not None:
                img = night.apply(img, rng)
            cv2.imwrite(str(tmp / "image_0" / f"{i:06d}.png"), img)
        P = np.zeros((3, 4))
        P[:, :3] = K.K
        (tmp / "calib.txt").write_text("P0: " + " ".join(f"{v:.12e}" for v in P.ravel()) + "\n")
        (tmp / "times.txt").write_text("".join(f"{t:.6e}\n" for t in reader.timestamps))
        if reader.poses is not None:
            write_kitti(tmp / "poses.txt", reader.poses)
    return out
