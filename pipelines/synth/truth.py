"""Per-pixel ground truth of a written synthetic sequence: depth, object ids, and the flow they imply."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pairvo.core.errors import InputError

from ..readers import CameraIntrinsics

#: depth PNGs store metres × DEPTH_SCALE as uint16 (KITTI depth convention); 0 = no geometry
DEPTH_SCALE = 256.0


def _read_u16(path: Path) -> np.ndarray:
    data = np.fromfile(path, dtype=np.uint8) if path.is_file() else np.zeros(0, np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise InputError(path, "missing or unreadable 16-bit PNG")
    if img.dtype != np.uint16 or img.ndim != 2:
        raise InputError(path, f"expected a single-channel uint16 PNG, got {img.dtype} with shape {img.shape}")
    return img


def load_depth(seq_dir: str | os.PathLike, index: int) -> np.ndarray:
    """Depth z of frame ``index`` in metres: (H, W) float32, 0 where there is no geometry (sky)."""
    return _read_u16(Path(seq_dir) / "depth" / f"{index:06d}.png").astype(np.float32) / DEPTH_SCALE


def load_object_ids(seq_dir: str | os.PathLike, index: int) -> np.ndarray:
    """Object id of frame ``index``: (H, W) uint16, 0 = static world, k > 0 = moving object k."""
    return _read_u16(Path(seq_dir) / "object_id" / f"{index:06d}.png")


def encode_depth(depth: np.ndarray) -> np.ndarray:
    """Metres (H, W) → uint16 (H, W), saturating beyond 255.99 m."""
    return np.clip(np.round(depth * DEPTH_SCALE), 0, 65535).astype(np.uint16)


def static_flow(
    depth: np.ndarray, K: CameraIntrinsics, T_a: np.ndarray, T_b: np.ndarray, precise: bool = True, step: int = 1
) -> np.ndarray:
    """Where each pixel of frame a moves in frame b if its point is static.

    ``depth`` (H, W) z of frame a (0 = none), ``T_a``, ``T_b`` (4, 4) camera-to-world.
    Returns (H, W, 2) float32 flow (du, dv); NaN where there is no depth or the point ends
    behind camera b. ``precise`` computes in float64 (ground truth); False in float32, ~2× faster
    and good to ~1e-3 px wherever the flow stays in the image (enough to smear a motion blur along).
    ``step`` > 1 evaluates only pixels (step·i, step·j): (⌈H/step⌉, ⌈W/step⌉, 2), still in pixels.
    """
    H, W = depth.shape
    dt: type[np.floating[Any]] = np.float64 if precise else np.float32
    z = depth[::step, ::step].astype(dt)
    u = np.arange(0, W, step, dtype=dt)[None, :]
    v = np.arange(0, H, step, dtype=dt)[:, None]
    xn, yn = (u - dt(K.cx)) / dt(K.fx), (v - dt(K.cy)) / dt(K.fy)
    T = (np.linalg.inv(T_b) @ T_a).astype(dt)
    R, t = T[:3, :3], T[:3, 3]
    # X_b = z · R (xn, yn, 1) + t, one component at a time on broadcast rows and columns
    xb, yb, zb = (z * (R[k, 0] * xn + R[k, 1] * yn + R[k, 2]) + t[k] for k in range(3))
    ok = (z > 0) & (zb > 1e-3)
    zs = np.where(ok, zb, dt(1.0))
    flow = np.empty(z.shape + (2,), np.float32)
    flow[..., 0] = dt(K.fx) * xb / zs + dt(K.cx) - u
    flow[..., 1] = dt(K.fy) * yb / zs + dt(K.cy) - v
    flow[~ok] = np.nan
    return flow
