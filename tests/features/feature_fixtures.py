"""Small KITTI-layout sequences the tests render themselves: two textured layers at two depths
seen by a camera translating sideways (so the flow has parallax and an essential matrix)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

W, H, F = 320, 160, 200.0


def texture(seed: int, w: int, h: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = rng.random((h, w)).astype(np.float32)
    img = cv2.GaussianBlur(noise, (0, 0), 1.5)
    img = (img - img.min()) / (img.max() - img.min())
    return (img * 255).astype(np.uint8)


def render(k: int, step: float = 3.0, near_factor: float = 2.5, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Frame k: far layer shifted by k·step px, near band (rows 90–150) by k·step·near_factor.
    Returns (image (H, W) uint8, object ids (H, W) uint16: 7 on a 'moving' block, else 0)."""
    far, near = texture(seed, W + 400, H), texture(seed + 1, W + 400, H)
    sx_far, sx_near = int(round(k * step)), int(round(k * step * near_factor))
    img = far[:, sx_far : sx_far + W].copy()
    img[90:150] = near[90:150, sx_near : sx_near + W]
    ids = np.zeros((H, W), np.uint16)
    ids[20:60, 200:260] = 7
    return img, ids


def make_sequence(
    folder: Path,
    n: int = 6,
    step: float = 3.0,
    near_factor: float = 2.5,
    broken: dict[int, bytes] | None = None,
    scene: dict | None = None,
    gains: list[float] | None = None,
) -> Path:
    """Write a KITTI sequence folder (image_0/, calib.txt, times.txt, poses.txt); ``broken``
    maps a frame index to the bytes written instead of its PNG; ``scene`` adds scene.json,
    object_id/ and depth/ as the renderer writes them; ``gains`` (n,) darkens each frame (night)."""
    (folder / "image_0").mkdir(parents=True)
    (folder / "calib.txt").write_text(f"P0: {F} 0 {W / 2} 0 0 {F} {H / 2} 0 0 0 1 0\n")
    (folder / "times.txt").write_text("".join(f"{i / 10:.6f}\n" for i in range(n)))
    # camera moves along −x so that the image content moves right... the poses are only labels here
    (folder / "poses.txt").write_text("".join(f"1 0 0 {-0.1 * i} 0 1 0 0 0 0 1 0\n" for i in range(n)))
    if scene is not None:
        (folder / "object_id").mkdir()
        (folder / "depth").mkdir()
        (folder / "scene.json").write_text(json.dumps(scene))
    for i in range(n):
        img, ids = render(i, step, near_factor)
        if gains is not None:
            img = np.clip(img * gains[i], 0, 255).astype(np.uint8)
        path = folder / "image_0" / f"{i:06d}.png"
        if broken and i in broken:
            path.write_bytes(broken[i])
        else:
            cv2.imwrite(str(path), img)
        if scene is not None:
            cv2.imwrite(str(folder / "object_id" / f"{i:06d}.png"), ids)
            cv2.imwrite(str(folder / "depth" / f"{i:06d}.png"), np.full((H, W), 10 * 256, np.uint16))
    return folder
