"""A rendered frame read back from the GPU (:mod:`.renderer`): :class:`RenderOutput`, and
:func:`read_back`, which brings the framebuffer's three attachments to output resolution.

Sky pixels (z ≤ 0) get the sky radiance and depth 0. With ``supersample`` s > 1 the frame was
rendered at s× and ``s×s`` blocks are area-averaged with the resolve pass's rules: radiance is
their mean, depth the harmonic mean of the covered samples' z (exact for a plane, because inverse
depth is affine in the image) and the object id the largest id of any sample (so every pixel a
moving object touched is labelled).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ..readers import CameraIntrinsics

if TYPE_CHECKING:  # for annotations only: moderngl itself is imported when a Renderer starts
    import moderngl


@dataclass
class RenderOutput:
    """One frame at output resolution: ``radiance`` (H, W) float32 linear, ``depth`` (H, W) float32
    metres (z, 0 = sky), ``object_id`` (H, W) uint16."""

    radiance: np.ndarray
    depth: np.ndarray
    object_id: np.ndarray


def read_back(fbo: moderngl.Framebuffer, K: CameraIntrinsics, supersample: int, sky_radiance: float) -> RenderOutput:
    """The frame in ``fbo`` (radiance f4, z f4, id u2 at ``K``'s size, the render resolution),
    brought down by the factor ``supersample`` to output resolution."""
    W, H = K.width, K.height
    col = np.frombuffer(fbo.read(components=1, attachment=0, dtype="f4"), np.float32).reshape(H, W)
    z = np.frombuffer(fbo.read(components=1, attachment=1, dtype="f4"), np.float32).reshape(H, W)
    ids = np.frombuffer(fbo.read(components=1, attachment=2, dtype="u2"), np.uint16).reshape(H, W)
    sky = z <= 0
    col = np.where(sky, np.float32(sky_radiance), col)
    s = supersample
    if s == 1:
        return RenderOutput(col.copy(), np.where(sky, 0, z).astype(np.float32), ids.copy())
    h, w = H // s, W // s
    # an exact integer factor makes INTER_AREA a plain block mean
    radiance = cv2.resize(col, (w, h), interpolation=cv2.INTER_AREA)
    geo = (~sky).astype(np.float32)
    inv = np.where(sky, np.float32(0), np.float32(1) / np.where(sky, np.float32(1), z))
    inv_mean = cv2.resize(inv, (w, h), interpolation=cv2.INTER_AREA)
    share = cv2.resize(geo, (w, h), interpolation=cv2.INTER_AREA)
    has = share > 0
    depth = np.where(has, share / np.where(has, inv_mean, 1), 0).astype(np.float32)
    object_id = ids[0::s, 0::s].copy()
    for i in range(s):
        for j in range(s):
            np.maximum(object_id, ids[i::s, j::s], out=object_id)
    return RenderOutput(radiance, depth, object_id)
