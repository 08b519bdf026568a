"""From linear radiance to an 8-bit sensor image: exposure, motion blur, gain noise, tone curve.

Night frames get what a real camera does in the dark: a long shutter smears the image along
the flow (motion blur), high gain amplifies shot and read noise, the tone curve crushes the
shadows (black level) and compresses contrast, and light sources bloom. Noise comes from a
generator seeded per frame, so the bytes are reproducible.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from .config import PhotometryConfig

BLUR_TAPS = 5


def motion_blur(radiance: np.ndarray, flow_prev: np.ndarray | None, shutter: float) -> np.ndarray:
    """Average ``radiance`` (H, W) along the path to the previous frame's position.

    ``flow_prev`` (H, W, 2): where each pixel was one frame earlier (NaN = unknown, e.g. sky,
    which is flat anyway), or a coarser (h, w, 2) field that is interpolated up; ``shutter``:
    exposure as a fraction of the frame interval.
    """
    if flow_prev is None or shutter <= 0:
        return radiance
    H, W = radiance.shape
    f = np.nan_to_num(flow_prev, nan=0.0)
    if f.shape[:2] != (H, W):  # a coarser flow field (smooth but for depth edges): interpolated up
        f = cv2.resize(f, (W, H), interpolation=cv2.INTER_LINEAR)
    u = np.arange(W, dtype=np.float32)[None, :]
    v = np.arange(H, dtype=np.float32)[:, None]
    acc = radiance.copy()  # tap 0 is the pixel itself
    for k in range(1, BLUR_TAPS):
        a = np.float32(shutter * k / (BLUR_TAPS - 1))
        acc += cv2.remap(
            radiance, u + a * f[..., 0], v + a * f[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
    return acc / BLUR_TAPS


def lens_blur(radiance: np.ndarray, object_id: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian PSF of std ``sigma`` px on ``radiance`` (H, W) float32, 3×3 support.

    Returns the blurred radiance and ``object_id`` (H, W) uint16 dilated over the same support
    (largest id wins), so that every pixel a moving object's light reaches stays labelled.
    """
    if sigma <= 0:
        return radiance, object_id
    out = cv2.GaussianBlur(radiance, (3, 3), sigma, borderType=cv2.BORDER_REPLICATE)
    ids = cv2.dilate(object_id, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
    return out, ids


def _wide_blur(x: np.ndarray, sigma: float, factor: int) -> np.ndarray:
    """Gaussian blur of std ``sigma`` px (H, W) done at 1/``factor`` of the resolution: a halo has
    no detail to lose, and the full-size kernels were most of a night frame's photometry cost."""
    H, W = x.shape
    small = cv2.resize(x, ((W + factor - 1) // factor, (H + factor - 1) // factor), interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), sigma / factor, borderType=cv2.BORDER_REPLICATE)
    return cv2.resize(small, (W, H), interpolation=cv2.INTER_LINEAR)


#: levels of the tone-curve table: the signal is quantised to 1/65535 before the curve
TONE_LEVELS = 65536


@lru_cache(maxsize=8)
def tone_table(black_level: float, gamma: float, contrast: float) -> np.ndarray:
    """The tone curve (black level, gamma, contrast, 8-bit rounding) as a (TONE_LEVELS,) uint8
    table over the signal in [0, 1]: one gather per pixel instead of five passes."""
    x = np.linspace(0.0, 1.0, TONE_LEVELS)
    x = np.clip((x - black_level) / max(1.0 - black_level, 1e-6), 0, 1)
    x = x ** (1.0 / gamma)
    x = contrast * x + (1.0 - contrast) * 0.04  # low contrast: a lifted, narrow range
    return np.clip(np.round(x * 255.0), 0, 255).astype(np.uint8)


def expose(radiance: np.ndarray, conf: PhotometryConfig, rng: np.random.Generator) -> np.ndarray:
    """Linear radiance (H, W) → uint8 (H, W)."""
    x = radiance.astype(np.float32) * np.float32(conf.exposure * conf.gain)  # a new array: changed in place below
    if conf.bloom > 0:
        over = np.maximum(x - 1.0, 0)
        x = x + conf.bloom * _wide_blur(over, 6.0, 4) + conf.bloom * 0.5 * _wide_blur(over, 2.0, 2)
    # sensor noise in DN (8-bit units) at the pre-curve stage: shot noise grows with the signal
    dn = np.clip(x, 0, 1, out=x)
    dn *= np.float32(255.0)
    if conf.noise_read > 0 or conf.noise_shot > 0:
        sigma = np.sqrt(np.float32(conf.noise_shot) * dn + np.float32(conf.noise_read**2))
        sigma *= np.float32(max(conf.gain, 1.0) ** 0.5)
        sigma *= rng.standard_normal(dn.shape, dtype=np.float32)
        dn += sigma
    np.clip(dn, 0, 255, out=dn)
    if conf.black_level == 0 and conf.gamma == 1 and conf.contrast == 1:  # a linear curve: just round
        return np.rint(dn, out=dn).astype(np.uint8)
    dn *= np.float32((TONE_LEVELS - 1) / 255.0)
    dn += np.float32(0.5)
    return tone_table(float(conf.black_level), float(conf.gamma), float(conf.contrast))[dn.astype(np.uint16)]
