"""Per-pixel ground truth of a written synthetic sequence: depth, object ids, and the flow they imply."""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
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


def static_flow(depth: np.ndarray, K: CameraIntrinsics, T_a: np.ndarray, T_b: np.ndarray) -> np.ndarray:
    """Where each pixel of frame a moves in frame b if its point is static.

    ``depth`` (H, W) z of frame a (0 = none), ``T_a``, ``T_b`` (4, 4) camera-to-world.
    Returns (H, W, 2) float32 flow (du, dv); NaN where there is no depth or the point ends
    behind camera b.
    """
    H, W = depth.shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    z = depth.astype(np.float64)
    X = np.stack([(u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z], -1)
    T = np.linalg.inv(T_b) @ T_a
    Xb = X @ T[:3, :3].T + T[:3, 3]
    ok = (z > 0) & (Xb[..., 2] > 1e-3)
    zb = np.where(ok, Xb[..., 2], 1.0)
    ub = K.fx * Xb[..., 0] / zb + K.cx
    vb = K.fy * Xb[..., 1] / zb + K.cy
    flow = np.stack([ub - u, vb - v], -1)
    flow[~ok] = np.nan
    return flow.astype(np.float32)
