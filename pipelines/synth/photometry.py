"""From linear radiance to an 8-bit sensor image: exposure, motion blur, gain noise, tone curve.

Night frames get what a real camera does in the dark: a long shutter smears the image along
the flow (motion blur), high gain amplifies shot and read noise, the tone curve crushes the
shadows (black level) and compresses contrast, and light sources bloom. Noise comes from a
generator seeded per frame, so the bytes are reproducible.
"""
from __future__ import annotations

import cv2
import numpy as np

from .config import PhotometryConfig

BLUR_TAPS = 5


def motion_blur(radiance: np.ndarray, flow_prev: np.ndarray | None, shutter: float) -> np.ndarray:
    """Average ``radiance`` (H, W) along the path to the previous frame's position.

    ``flow_prev`` (H, W, 2): where each pixel was one frame earlier (NaN = unknown, e.g. sky,
    which is flat anyway); ``shutter``: exposure as a fraction of the frame interval.
    """
    if flow_prev is None or shutter <= 0:
        return radiance
    H, W = radiance.shape
    f = np.nan_to_num(flow_prev, nan=0.0)
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    acc = np.zeros_like(radiance)
    for k in range(BLUR_TAPS):
        a = shutter * k / (BLUR_TAPS - 1)
        acc += cv2.remap(radiance, u + a * f[..., 0], v + a * f[..., 1], cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    return acc / BLUR_TAPS


def expose(radiance: np.ndarray, conf: PhotometryConfig, rng: np.random.Generator) -> np.ndarray:
    """Linear radiance (H, W) → uint8 (H, W)."""
    x = radiance.astype(np.float32) * np.float32(conf.exposure * conf.gain)
    if conf.bloom > 0:
        over = np.maximum(x - 1.0, 0)
        x = x + conf.bloom * cv2.GaussianBlur(over, (0, 0), 6.0) + conf.bloom * 0.5 * cv2.GaussianBlur(over, (0, 0), 2.0)
    # sensor noise in DN (8-bit units) at the pre-curve stage: shot noise grows with the signal
    dn = np.clip(x, 0, 1) * 255.0
    sigma = np.sqrt(conf.noise_shot * dn + conf.noise_read ** 2) * max(conf.gain, 1.0) ** 0.5
    if conf.noise_read > 0 or conf.noise_shot > 0:
        dn = dn + sigma * rng.standard_normal(dn.shape).astype(np.float32)
    x = np.clip(dn / 255.0, 0, 1)
    x = np.clip((x - conf.black_level) / max(1.0 - conf.black_level, 1e-6), 0, 1)
    x = x ** (1.0 / conf.gamma)
    x = conf.contrast * x + (1.0 - conf.contrast) * 0.04  # low contrast: a lifted, narrow range
    return np.clip(np.round(x * 255.0), 0, 255).astype(np.uint8)
