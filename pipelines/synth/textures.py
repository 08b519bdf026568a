"""Procedural grayscale textures with real high-frequency detail, generated from a seed.

Every texture is periodic (it tiles without seams) so that repeating it over a facade or a
road adds no artificial edges; noise is made periodic by filtering white noise in the Fourier
domain, and drawn shapes are wrapped around the borders. Values are albedo in [0, 1].
"""

from __future__ import annotations

from enum import IntEnum

import cv2
import numpy as np

TEX_SIZE = 512


class Material(IntEnum):
    """Layers of the texture array; the value is the layer index the shaders receive."""

    ASPHALT = 0
    GRASS = 1
    PAVING = 2
    BRICK = 3
    FACADE = 4
    CONCRETE = 5
    BARK = 6
    FOLIAGE = 7
    CAR = 8
    SIGN = 9
    CLOTH = 10
    HEDGE = 11
    METAL = 12
    HILL = 13
    ROOF = 14
    GRAVEL = 15
    WHITE = 16  # emissive lamps / headlights
    MACRO = 17  # ground-scale variation (wear, soil, patchy grass), laid over every ground material


#: physical size (m) one texture tile covers, for world-space UVs
TILE_METRES = {
    Material.ASPHALT: 4.0,
    Material.GRASS: 3.0,
    Material.PAVING: 3.0,
    Material.BRICK: 2.0,
    Material.FACADE: 6.0,
    Material.CONCRETE: 4.0,
    Material.BARK: 1.5,
    Material.FOLIAGE: 3.0,
    Material.CAR: 1.0,
    Material.SIGN: 1.0,
    Material.CLOTH: 1.0,
    Material.HEDGE: 2.0,
    Material.METAL: 2.0,
    Material.HILL: 60.0,
    Material.ROOF: 4.0,
    Material.GRAVEL: 2.0,
    Material.WHITE: 1.0,
    Material.MACRO: 23.0,
}


def fbm(rng: np.random.Generator, beta: float = 1.0, size: int = TEX_SIZE, kmin: float = 1.0) -> np.ndarray:
    """Periodic 1/f^β noise (size, size), zero mean, unit std."""
    white = rng.standard_normal((size, size))
    fy = np.fft.fftfreq(size)[:, None] * size
    fx = np.fft.rfftfreq(size)[None, :] * size
    k = np.sqrt(fx**2 + fy**2)
    filt = np.where(k >= kmin, 1.0 / np.maximum(k, 1.0) ** beta, 0.0)
    out = np.fft.irfft2(np.fft.rfft2(white) * filt, s=(size, size))
    return (out - out.mean()) / (out.std() + 1e-12)


def aniso_noise(rng: np.random.Generator, sx: float, sy: float, size: int = TEX_SIZE) -> np.ndarray:
    """Periodic noise with Gaussian correlation lengths ``sx``, ``sy`` pixels; unit std."""
    white = rng.standard_normal((size, size))
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.rfftfreq(size)[None, :]
    filt = np.exp(-2 * np.pi**2 * ((fx * sx) ** 2 + (fy * sy) ** 2))
    out = np.fft.irfft2(np.fft.rfft2(white) * filt, s=(size, size))
    return (out - out.mean()) / (out.std() + 1e-12)


def _wrapped_discs(
    rng: np.random.Generator,
    n: int,
    r_range: tuple[float, float],
    tones: tuple[float, float],
    base: np.ndarray,
    squash: float = 1.0,
) -> np.ndarray:
    """Draw ``n`` filled ellipses with random tones over ``base``, wrapping around the borders."""
    s = base.shape[0]
    canvas = np.tile(base.astype(np.float32), (2, 2))
    for _ in range(n):
        x, y = rng.uniform(0, s, 2)
        r = rng.uniform(*r_range)
        tone = float(rng.uniform(*tones))
        ang = float(rng.uniform(0, 180))
        for dx in (0, s):
            for dy in (0, s):
                cv2.ellipse(
                    canvas,
                    (int((x + dx) * 16), int((y + dy) * 16)),
                    (max(int(r * 16), 16), max(int(r * squash * 16), 16)),
                    ang,
                    0,
                    360,
                    tone,
                    -1,
                    cv2.LINE_AA,
                    4,
                )
    h = s // 2
    return canvas[h : h + s, h : h + s]


def _norm(x: np.ndarray, mean: float, std: float) -> np.ndarray:
    return np.clip(mean + std * (x - x.mean()) / (x.std() + 1e-12), 0.0, 1.0)


def asphalt(rng):
    base = 0.6 * fbm(rng, 1.2) + 0.8 * rng.standard_normal((TEX_SIZE, TEX_SIZE))
    img = _norm(cv2.GaussianBlur(base, (3, 3), 0.6), 0.32, 0.08)
    # repair patches and stains: mid-scale blobs that stay visible once the mip level blurs the grain
    img = _wrapped_discs(rng, 14, (12.0, 40.0), (0.2, 0.42), img, squash=0.6)
    img = _wrapped_discs(rng, 120, (2.0, 6.0), (0.15, 0.5), img, squash=0.7)
    img = _wrapped_discs(rng, 900, (0.6, 1.6), (0.12, 0.6), img)
    cracks = np.abs(aniso_noise(rng, 1.5, 25.0)) < 0.04  # thin sealed cracks
    img[cracks] *= 0.55
    return img


def grass(rng):
    blades = aniso_noise(rng, 0.8, 3.0) + aniso_noise(rng, 3.0, 0.8)
    img = _norm(0.8 * blades + 0.6 * fbm(rng, 1.3) + 0.3 * rng.standard_normal((TEX_SIZE,) * 2), 0.33, 0.12)
    # clumps, bare patches and weeds at 5-30 cm: the texture of a real verge at a few metres
    # tussocks and bare soil at 10-40 cm, then clumps, bare patches and weeds at 5-30 cm: the
    # texture of a real verge at a few metres, with contrast that survives the mip levels at 10-30 m
    img = _wrapped_discs(rng, 90, (15.0, 45.0), (0.1, 0.55), img, squash=0.6)
    img = _wrapped_discs(rng, 300, (3.0, 10.0), (0.12, 0.6), img, squash=0.6)
    return _wrapped_discs(rng, 1200, (1.0, 3.0), (0.08, 0.65), img, squash=0.5)


def gravel(rng):
    img = _norm(fbm(rng, 1.0), 0.45, 0.05)
    return _wrapped_discs(rng, 2500, (1.5, 4.5), (0.25, 0.75), img, squash=0.7)


def paving(rng):
    """Slabs in a running bond with random lengths, offsets and tones: no lattice that a tracker
    could alias on (a regular grid moving one period per frame looks static to optical flow)."""
    s = TEX_SIZE
    img = _norm(fbm(rng, 1.1) + 0.5 * rng.standard_normal((s, s)), 0.5, 0.05)
    joint = np.zeros((s, s), bool)
    y = 0
    row_h = s // 8  # 37.5 cm courses on the 3 m tile (a whole number, so the tile still wraps)
    for _r in range(8):
        x = int(rng.integers(0, s))
        x_end = x + s
        while x < x_end:
            w = int(rng.integers(row_h * 0.8, row_h * 2.2))
            w = min(w, x_end - x)
            xs = np.arange(x, x + w) % s
            img[y : y + row_h, xs] += rng.uniform(-0.1, 0.1)
            joint[y : y + row_h, xs[: int(rng.integers(2, 4))]] = True
            x += w
        joint[y : y + int(rng.integers(2, 4)), :] = True
        y += row_h
    img[joint] *= rng.uniform(0.35, 0.55)
    img = _wrapped_discs(rng, 30, (4.0, 16.0), (0.3, 0.55), np.clip(img, 0, 1), squash=0.6)  # stains, chips
    return np.clip(img, 0, 1)


def brick(rng):
    s = TEX_SIZE
    bh, bw = 16, 64  # 2 m tile: 6.25 cm courses, 25 cm bricks
    img = np.zeros((s, s))
    rows = s // bh
    for r in range(rows):
        off = (bw // 2) * (r % 2)
        tones = rng.uniform(0.3, 0.6, s // bw + 1)
        for c in range(s // bw + 1):
            x0 = (c * bw + off) % s
            xs = (np.arange(bw) + x0) % s
            img[r * bh : (r + 1) * bh, xs] = tones[c]
    img += 0.05 * fbm(rng, 0.8) + 0.04 * rng.standard_normal((s, s))
    y, x = np.mgrid[0:s, 0:s]
    mortar = (y % bh < 3) | (((x - (bw // 2) * ((y // bh) % 2)) % bw) < 3)
    img[mortar] = 0.75 + 0.05 * rng.standard_normal(int(mortar.sum()))
    return np.clip(img, 0, 1)


def facade(rng):
    s = TEX_SIZE
    wall = _norm(fbm(rng, 1.0) + 0.4 * rng.standard_normal((s, s)), 0.62, 0.07)
    img = _wrapped_discs(rng, 40, (3.0, 12.0), (0.45, 0.75), wall, squash=0.5)  # weathering stains
    # plaster panels: faint joints every 0.75 m
    img[(np.arange(s) % 64) < 2, :] *= 0.8
    cell = s // 2  # two storeys × two bays per 6 m tile
    for by in range(2):
        for bx in range(2):
            x0, y0 = bx * cell + cell // 5, by * cell + cell // 4
            w, h = cell * 3 // 5, cell // 2
            img[y0 - 6 : y0 + h + 6, x0 - 6 : x0 + w + 6] = 0.85  # frame
            glass = rng.uniform(0.08, 0.3) + 0.25 * np.linspace(0, 1, w)[None, :] * rng.uniform(-1, 1)
            refl = 0.06 * aniso_noise(rng, 6, 2)[:h, :w]
            img[y0 : y0 + h, x0 : x0 + w] = np.clip(glass + refl, 0, 1)
            img[y0 : y0 + h, x0 + w // 2 - 2 : x0 + w // 2 + 2] = 0.8  # mullion
            img[y0 + h // 3 - 2 : y0 + h // 3 + 2, x0 : x0 + w] = 0.8  # transom
            img[y0 + h + 6 : y0 + h + 14, x0 - 10 : x0 + w + 10] = 0.35  # sill shadow
            if rng.random() < 0.5:  # curtains / blinds: bright slats behind part of the glass
                k = int(rng.integers(2, 5))
                img[y0 : y0 + h // k, x0 : x0 + w] = 0.7 - 0.2 * (np.arange(h // k)[:, None] % 6 < 2)
            if rng.random() < 0.35:  # a shop sign or plate with lettering below the window
                sy, sx = y0 + h + 18, x0 + int(rng.integers(0, w // 3))
                img[sy : sy + 22, sx : sx + w // 2] = 0.1
                for c in range(sx + 4, sx + w // 2 - 8, 10):
                    img[sy + 5 : sy + 17, c : c + 6] = rng.uniform(0.7, 0.95)
    return np.clip(img, 0, 1)


def concrete(rng):
    s = TEX_SIZE
    img = _norm(fbm(rng, 1.4) + 0.25 * rng.standard_normal((s, s)), 0.55, 0.07)
    img[(np.arange(s) % 128) < 2, :] *= 0.6  # formwork joints
    img[:, (np.arange(s) % 256) < 2] *= 0.6
    return _wrapped_discs(rng, 60, (3, 14), (0.35, 0.5), img, squash=0.5)


def bark(rng):
    streaks = aniso_noise(rng, 1.2, 18.0)
    cracks = np.abs(aniso_noise(rng, 2.0, 30.0)) < 0.15
    img = _norm(streaks + 0.4 * fbm(rng, 1.0) + 0.3 * rng.standard_normal((TEX_SIZE,) * 2), 0.3, 0.08)
    img[cracks] *= 0.4
    return img


def foliage(rng, n=5000, r=(2.0, 6.0)):
    base = _norm(fbm(rng, 1.2), 0.1, 0.04)
    # leaf clusters in sun and gaps in shade: strong contrast at 5-30 cm, as real crowns have
    img = _wrapped_discs(rng, 60, (12.0, 30.0), (0.04, 0.25), base, squash=0.7)
    img = _wrapped_discs(rng, n, r, (0.08, 0.65), img, squash=0.55)
    return np.clip(img + 0.03 * rng.standard_normal(img.shape), 0, 1)


def car(rng):
    """One car face: body below, glass band above, door seams, a light cluster and a plate."""
    s = TEX_SIZE
    img = np.full((s, s), 0.55) + 0.02 * fbm(rng, 1.5)
    img[: int(s * 0.42)] = (
        0.12 + 0.2 * np.linspace(1, 0, int(s * 0.42))[:, None] + 0.05 * aniso_noise(rng, 8, 1.5)[: int(s * 0.42)]
    )
    img[int(s * 0.42) : int(s * 0.46)] = 0.25
    for x in (s // 3, 2 * s // 3):
        img[int(s * 0.46) : int(s * 0.9), x - 2 : x + 2] = 0.2  # door seams
    img[int(s * 0.6) : int(s * 0.62), s // 3 - 40 : s // 3 - 10] = 0.85  # handles
    img[int(s * 0.6) : int(s * 0.62), 2 * s // 3 - 40 : 2 * s // 3 - 10] = 0.85
    img[int(s * 0.52) : int(s * 0.6), 10:70] = 0.9  # light cluster
    img[int(s * 0.52) : int(s * 0.6), s - 70 : s - 10] = 0.9
    img[int(s * 0.7) : int(s * 0.78), s // 2 - 60 : s // 2 + 60] = 0.95  # plate
    for k in range(6):
        img[int(s * 0.72) : int(s * 0.76), s // 2 - 50 + 18 * k : s // 2 - 40 + 18 * k] = 0.1
    img[int(s * 0.9) :] = 0.08  # sill / tyres
    return np.clip(img + 0.015 * rng.standard_normal((s, s)), 0, 1)


def sign(rng):
    s = TEX_SIZE
    img = np.full((s, s), 0.9)
    img[:24], img[-24:], img[:, :24], img[:, -24:] = 0.15, 0.15, 0.15, 0.15
    for _ in range(14):
        x, y = rng.integers(50, s - 120, 2)
        w, h = rng.integers(20, 90), rng.integers(25, 60)
        img[y : y + h, x : x + w] = rng.uniform(0.05, 0.4)
    return img


def cloth(rng):
    s = TEX_SIZE
    stripes = 0.5 + 0.3 * np.sign(np.sin(np.arange(s) * 2 * np.pi / rng.integers(16, 64)))[:, None]
    return _norm(stripes * np.ones((1, s)) + 0.4 * fbm(rng, 1.0), 0.4, 0.15)


def metal(rng):
    return _norm(aniso_noise(rng, 1.0, 40.0) + 0.3 * rng.standard_normal((TEX_SIZE,) * 2), 0.55, 0.05)


def hill(rng):
    return _norm(fbm(rng, 0.9) + 0.5 * fbm(rng, 0.3), 0.25, 0.08)


def macro(rng):
    """Mean-0.5 variation over a 23 m tile (4.5 cm a texel): worn and dark patches, soil, grass
    tufts. Multiplied into the ground's materials it breaks their few-metre repetition."""
    img = _norm(0.7 * fbm(rng, 1.3, kmin=2.0) + 0.3 * fbm(rng, 0.8, kmin=8.0), 0.5, 0.12)
    img = _wrapped_discs(rng, 500, (3.0, 12.0), (0.2, 0.8), img, squash=0.6)
    return _wrapped_discs(rng, 1500, (1.0, 3.0), (0.25, 0.75), img, squash=0.7)


def roof(rng):
    s = TEX_SIZE
    img = _norm(fbm(rng, 1.0), 0.35, 0.04)
    y, x = np.mgrid[0:s, 0:s]
    img[(y % 32) < 4] *= 0.5
    img[((x + 16 * ((y // 32) % 2)) % 32) < 2] *= 0.7
    return img


_MAKERS = {
    Material.ASPHALT: asphalt,
    Material.GRASS: grass,
    Material.PAVING: paving,
    Material.BRICK: brick,
    Material.FACADE: facade,
    Material.CONCRETE: concrete,
    Material.BARK: bark,
    Material.FOLIAGE: foliage,
    Material.CAR: car,
    Material.SIGN: sign,
    Material.CLOTH: cloth,
    Material.HEDGE: lambda rng: foliage(rng, 6000, (1.5, 4.0)),
    Material.METAL: metal,
    Material.HILL: hill,
    Material.ROOF: roof,
    Material.GRAVEL: gravel,
    Material.WHITE: lambda rng: np.ones((TEX_SIZE, TEX_SIZE)),
    Material.MACRO: macro,
}


#: the asphalt texture's own mean albedo (scene.asphalt_albedo's default)
ASPHALT_ALBEDO = 0.32


def make_textures(seed: int, asphalt_albedo: float = ASPHALT_ALBEDO, asphalt_contrast: float = 1.0) -> np.ndarray:
    """All material textures for one scene seed: (len(Material), 512, 512) uint8. ``asphalt_albedo`` and
    ``asphalt_contrast`` re-tone the asphalt (mean and deviations from it; the defaults leave it as made)."""
    out = np.empty((len(Material), TEX_SIZE, TEX_SIZE), np.uint8)
    for m in Material:
        rng = np.random.default_rng([int(seed), int(m)])
        img = _MAKERS[m](rng)
        if m is Material.ASPHALT and (asphalt_albedo, asphalt_contrast) != (ASPHALT_ALBEDO, 1.0):
            img = asphalt_albedo + asphalt_contrast * (img - img.mean()) * (asphalt_albedo / ASPHALT_ALBEDO)
        out[m] = np.round(np.clip(img, 0, 1) * 255).astype(np.uint8)
    return out
