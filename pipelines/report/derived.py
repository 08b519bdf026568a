"""Derived test data from real frames: the real KITTI clip resized to the renderer's resolution,
and *derived night* versions of it.

Reports label these "real" and "derived": the geometry and motion are real, the night
photometry of a derived set is simulated on top of real daylight images. Two variants
(:data:`NIGHT_VARIANTS`):

* ``derived_night_dim`` — the day image darkened uniformly: exposure gain, gamma (crushed
  shadows), horizontal motion blur, read and shot noise, black level. ``NightEffect()``.
* ``derived_night_lit`` — the same sensor chain after a *lighting* stage that adds what night
  footage has and the dim copy lacks: a headlight cone on the road ahead, pools of light under
  street lamps fixed in the world along the clip's ground-truth path, and the lamp heads as
  saturated discs with bloom.

The lighting is a photometric approximation, not a renderer. The day image / 255 stands in for
the scene's albedo (sunlight shading and shadows included); the night radiance of a pixel is
``albedo × irradiance + emission`` in units where 1 is the day image's own white. Geometry
comes from one assumption: a level road plane ``camera_height_m`` below the camera. A pixel below
the horizon (normalised ``y = (v − cy) / fy > 0``) is taken to lie on that plane at depth
``Z = h / y`` (capped at ``road_max``); a pixel above it is a surface ``above_horizon`` metres
away; a band of about a degree blends the two, and walls, cars and trees below the horizon are
lit as if they were road. The headlights sit at the camera centre (not at bumper height); their
irradiance falls off with distance² (with a near-distance floor) and with the angle from a beam
axis pitched slightly down (an elliptical Gaussian: wide horizontally, narrow vertically, like a
low beam). Street lamps light road pixels only, ∝ cos(surface) · cos^k(emission) / distance²;
no occlusion, no shadows, no reflections. The sensor chain (gain, gamma, blur, noise, black
level, clipping) then runs on the night radiance as it does for the dim copy, so the lamp heads
(radiance far above white) saturate at 255 whatever the exposure.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pairvo.core.atomic import atomic_dir
from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M
from pairvo.core.errors import InputError
from pairvo.core.trajectory_io import write_kitti
from pairvo.pipelines.readers import CameraIntrinsics, KittiReader, ResizedReader

#: the distance (m) at which ``NightEffect.headlights`` is the on-axis irradiance
HEADLIGHT_REF_M = 10.0
#: a lamp head's radiance (× the day image's white): far above anything the chain can keep below 255
LAMP_HEAD_RADIANCE = 1.0e3
#: normalised y below which a pixel is not road; the road weight rises over the next HORIZON_BAND
HORIZON_EPS, HORIZON_BAND = 0.002, 0.02
#: lamp heads nearer than this along the optical axis (m) are not drawn
LAMP_NEAR_M = 1.0
#: bloom σ limits (px)
BLOOM_SIGMA_PX = (2.0, 40.0)
LAMP_SIDES = ("left", "right", "alternate")


def _intrinsics(K) -> tuple[float, float, float, float]:
    if isinstance(K, CameraIntrinsics):
        return K.fx, K.fy, K.cx, K.cy
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K must be CameraIntrinsics or a (3, 3) matrix, got shape {K.shape}")
    return float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


@dataclass(frozen=True)
class NightEffect:
    """Parameters of the derived-night photometry: an optional lighting stage, then the sensor
    chain (gain, gamma, blur, noise, black level; applied in this order).

    Every lighting option is off by default, so ``NightEffect()`` is the plain dim effect: the
    day image is its own irradiance (``ambient = 1``). Distances are metres, angles degrees.
    """

    gain: float = 0.22  # exposure: scene radiance scaled down (low light)
    gamma: float = 1.6  # crushed shadows: dark tones pushed further down
    blur_px: int = 5  # horizontal motion blur length (long exposure)
    read_noise: float = 2.0  # sensor read noise, grey levels (σ)
    shot_noise: float = 0.9  # gain (shot) noise: σ = shot_noise · sqrt(signal)
    black_level: float = 3.0  # grey levels subtracted before clipping
    # --- lighting: irradiance = ambient + headlights + lamps (× the day image's albedo)
    ambient: float = 1.0  # sky / ambient irradiance (1: the day image as it is)
    camera_height_m: float = DEFAULT_CAMERA_HEIGHT_M  # the road plane below the camera
    headlights: float = 0.0  # on-axis headlight irradiance at HEADLIGHT_REF_M (0: off)
    headlight_half_angle_deg: float = 22.0  # horizontal half-angle at half intensity
    headlight_vertical_half_angle_deg: float = 8.0  # vertical half-angle at half intensity
    headlight_pitch_deg: float = 3.0  # beam axis below the optical axis
    headlight_near_m: float = 3.0  # distance floor: 1 / (d² + near²)
    above_horizon_m: float = 12.0  # assumed distance of what lies above the horizon
    road_max_m: float = 80.0  # road depth cap near the horizon
    lamps: float = 0.0  # irradiance straight below a street lamp (0: no lamps)
    lamp_spacing: float = 25.0  # along the ground-truth path
    lamp_offset: float = 5.0  # lateral, from the path
    lamp_height: float = 7.0  # lamp head above the road
    lamp_side: str = "alternate"  # "left", "right" or "alternate"
    lamp_phase: float = 10.0  # path length of the first lamp ahead of the first frame
    lamp_lookahead: float = 100.0  # lamps are placed this far beyond the last frame
    lamp_exponent: float = 1.0  # emission ∝ cos^k of the angle from straight down
    lamp_heads: bool = False  # draw the lamp heads as saturated discs
    lamp_head_radius: float = 0.3  # m
    bloom: float = 0.0  # peak radiance of the glow around a lamp head (0: none)
    bloom_radius: float = 0.8  # glow σ in metres at the lamp (px = fx · radius / depth, clipped)

    def __post_init__(self):
        if self.lamp_side not in LAMP_SIDES:
            raise ValueError(f"lamp_side must be one of {LAMP_SIDES}, got {self.lamp_side!r}")
        if self.camera_height_m <= 0 or self.lamp_spacing <= 0 or self.lamp_height <= 0:
            raise ValueError("camera_height, lamp_spacing and lamp_height must be positive")

    # ------------------------------------------------------------ what it needs

    @property
    def lit(self) -> bool:
        """Whether there is a lighting stage at all (False: the plain dim effect)."""
        return self.ambient != 1.0 or self.headlights > 0 or self.needs_lamps

    @property
    def needs_lamps(self) -> bool:
        """Whether :meth:`apply` needs lamp positions (and so a pose): lamp pools or heads or bloom."""
        return self.lamps > 0 or self.lamp_heads or self.bloom > 0

    @property
    def needs_intrinsics(self) -> bool:
        return self.headlights > 0 or self.needs_lamps

    # ------------------------------------------------------------ world

    def place_lamps(self, poses: np.ndarray) -> np.ndarray:
        """Street-lamp heads in the world, (M, 3), placed once per sequence along its trajectory.

        ``poses`` (N, 4, 4) camera-to-world (KITTI convention: camera x right, y down, z forward;
        rows with NaN are skipped). A lamp every ``lamp_spacing`` m of path length, starting
        ``lamp_phase`` m along the path (and one spacing before it, behind the first frame),
        up to ``lamp_lookahead`` m beyond the last frame (the path is extended straight along
        the first / last frame's optical axis); each at ``lamp_offset`` m to the side (``right``
        is +x of the camera at that point) and ``lamp_height`` m above the road, which lies
        ``camera_height_m`` below the camera.
        """
        P = np.asarray(poses, dtype=np.float64)
        P = P[np.isfinite(P.reshape(len(P), -1)).all(1)]
        if len(P) == 0:
            raise ValueError("no finite pose to place street lamps along")
        t = P[:, :3, 3]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(t, axis=0), axis=1))])
        first = self.lamp_phase - self.lamp_spacing * np.ceil(self.lamp_phase / self.lamp_spacing + 1e-9)
        # first lamp one spacing behind s = 0 at most; lamp k's side alternates with k
        along = np.arange(first, s[-1] + self.lamp_lookahead + 1e-9, self.lamp_spacing)
        out = []
        for k, sk in enumerate(along):
            if sk <= 0:
                R, p = P[0, :3, :3], t[0] + P[0, :3, 2] * sk
            elif sk >= s[-1]:
                R, p = P[-1, :3, :3], t[-1] + P[-1, :3, 2] * (sk - s[-1])
            else:
                i = int(np.searchsorted(s, sk, side="right")) - 1
                frac = (sk - s[i]) / max(s[i + 1] - s[i], 1e-12)
                R, p = P[i, :3, :3], t[i] + frac * (t[i + 1] - t[i])
            side = {"right": 1.0, "left": -1.0}.get(self.lamp_side, 1.0 if k % 2 == 0 else -1.0)
            offset = np.array([side * self.lamp_offset, self.camera_height_m - self.lamp_height, 0.0])
            out.append(p + R @ offset)
        return np.asarray(out).reshape(-1, 3)

    @staticmethod
    def lamps_in_camera(pose: np.ndarray, lamps: np.ndarray) -> np.ndarray:
        """World lamp positions (M, 3) → the camera frame of ``pose`` (camera-to-world)."""
        pose = np.asarray(pose, dtype=np.float64)
        R, t = pose[:3, :3], pose[:3, 3]
        return (np.asarray(lamps, dtype=np.float64) - t) @ R

    def project_lamps(self, K, pose: np.ndarray, lamps: np.ndarray) -> np.ndarray:
        """The lamp heads in front of the camera → (M', 3) rows of pixel u, v and depth z (m)."""
        fx, fy, cx, cy = _intrinsics(K)
        Lc = self.lamps_in_camera(pose, lamps)
        Lc = Lc[Lc[:, 2] > LAMP_NEAR_M]
        return np.stack([cx + fx * Lc[:, 0] / Lc[:, 2], cy + fy * Lc[:, 1] / Lc[:, 2], Lc[:, 2]], 1)

    # ------------------------------------------------------------ photometry

    def lighting(
        self, shape: tuple[int, int], K=None, pose: np.ndarray | None = None, lamps: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The lighting stage → (irradiance, emission), each (H, W) float32.

        Night radiance = albedo (day image / 255) × irradiance + emission; both are 1 / 0 for
        the dim effect. ``K``: intrinsics of the image (CameraIntrinsics or (3, 3)); ``pose``:
        its camera-to-world (4, 4); ``lamps``: :meth:`place_lamps` of the sequence. A pose with
        NaN (a frame without ground truth) gets no lamps.
        """
        H, W = shape
        irradiance = np.full((H, W), self.ambient, np.float32)
        emission = np.zeros((H, W), np.float32)
        if not self.needs_intrinsics:
            return irradiance, emission
        if K is None:
            raise ValueError("this NightEffect lights the scene: apply() needs the image's intrinsics K")
        if self.needs_lamps and (pose is None or lamps is None):
            raise ValueError(
                "this NightEffect has street lamps: apply() needs the frame's pose and "
                "lamps=effect.place_lamps(poses) of the sequence"
            )
        fx, fy, cx, cy = _intrinsics(K)
        x = ((np.arange(W, dtype=np.float64) - cx) / fx)[None, :]
        y = ((np.arange(H, dtype=np.float64) - cy) / fy)[:, None]
        x, y = np.broadcast_to(x, (H, W)), np.broadcast_to(y, (H, W))
        h = self.camera_height_m
        road = _smoothstep((y - HORIZON_EPS) / HORIZON_BAND)  # 0 above the horizon, 1 on the road
        z_road = np.minimum(h / np.maximum(y, HORIZON_EPS), self.road_max_m)
        ray = np.sqrt(1.0 + x * x + y * y)
        if self.headlights > 0:
            p = np.radians(self.headlight_pitch_deg)
            along = y * np.sin(p) + np.cos(p)  # ray in the beam's frame
            vert = y * np.cos(p) - np.sin(p)
            th, tv = np.arctan2(x, along), np.arctan2(vert, along)
            cone = np.exp(
                -np.log(2.0)
                * (
                    (th / np.radians(self.headlight_half_angle_deg)) ** 2
                    + (tv / np.radians(self.headlight_vertical_half_angle_deg)) ** 2
                )
            )
            cone = np.where(along > 0, cone, 0.0)
            n2 = self.headlight_near_m**2

            def falloff(d):
                return (HEADLIGHT_REF_M**2 + n2) / (d * d + n2)

            dist = road * falloff(z_road * ray) + (1.0 - road) * falloff(self.above_horizon_m)
            irradiance += (self.headlights * cone * dist).astype(np.float32)
        if not self.needs_lamps:
            return irradiance, emission
        assert pose is not None and lamps is not None  # refused above when the lamps lack them
        pose = np.asarray(pose, dtype=np.float64)
        if not np.isfinite(pose).all() or len(lamps) == 0:
            return irradiance, emission
        Lc = self.lamps_in_camera(pose, lamps)
        if self.lamps > 0:
            X, Y, Z = z_road * x, z_road * y, z_road  # road points, camera frame
            pools = np.zeros((H, W))
            for lx, ly, lz in Lc:
                d2 = (lx - X) ** 2 + (ly - Y) ** 2 + (lz - Z) ** 2
                cos = np.clip((Y - ly) / np.sqrt(d2), 0.0, 1.0)  # road normal is −y; lamp above
                pools += cos ** (1.0 + self.lamp_exponent) / d2
            irradiance += (self.lamps * self.lamp_height**2 * road * pools).astype(np.float32)
        if self.lamp_heads or self.bloom > 0:
            uu = np.arange(W, dtype=np.float64)[None, :]
            vv = np.arange(H, dtype=np.float64)[:, None]
            for u, v, z in self.project_lamps(K, pose, lamps):
                sigma = float(np.clip(fx * self.bloom_radius / z, *BLOOM_SIGMA_PX))
                reach = 4.0 * sigma if self.bloom > 0 else fx * self.lamp_head_radius / z + 2.0
                if u < -reach or u > W - 1 + reach or v < -reach or v > H - 1 + reach:
                    continue
                r2 = (uu - u) ** 2 + (vv - v) ** 2
                if self.bloom > 0:
                    emission += (self.bloom * np.exp(-r2 / (2.0 * sigma * sigma))).astype(np.float32)
                if self.lamp_heads:
                    radius = max(fx * self.lamp_head_radius / z, 0.75)
                    cover = np.clip(radius + 0.5 - np.sqrt(r2), 0.0, 1.0)
                    emission += (LAMP_HEAD_RADIANCE * cover).astype(np.float32)
        return irradiance, emission

    def apply(
        self,
        image: np.ndarray,
        rng: np.random.Generator,
        K=None,
        pose: np.ndarray | None = None,
        lamps: np.ndarray | None = None,
    ) -> np.ndarray:
        """(H, W) uint8 → (H, W) uint8 night version.

        The dim effect needs only ``image`` and ``rng``; a lit one needs ``K`` (headlights,
        lamps) and ``pose`` + ``lamps`` (street lamps; see :meth:`lighting`). One normal draw
        of the image's size from ``rng`` per call either way.
        """
        x: np.ndarray  # float32 (cv2's stubs type filter2D's result as any numeric array)
        if not self.lit:
            x = (image.astype(np.float32) / 255.0) ** self.gamma * 255.0 * self.gain
        else:
            irradiance, emission = self.lighting(image.shape[:2], K, pose, lamps)
            radiance = image.astype(np.float32) / 255.0 * irradiance + emission
            x = radiance**self.gamma * 255.0 * self.gain
        if self.blur_px > 1:
            kernel = np.full((1, self.blur_px), 1.0 / self.blur_px, np.float32)
            x = cv2.filter2D(x, -1, kernel, borderType=cv2.BORDER_REFLECT)
        noise = rng.normal(0.0, 1.0, x.shape).astype(np.float32)
        x = x + noise * np.sqrt(self.read_noise**2 + self.shot_noise**2 * np.maximum(x, 0))
        return np.clip(np.rint(x - self.black_level), 0, 255).astype(np.uint8)


#: the derived-night variants the report scores (data folders ``kitti_<name>``)
NIGHT_VARIANTS: dict[str, NightEffect] = {
    "derived_night_dim": NightEffect(),
    "derived_night_lit": NightEffect(
        gain=0.5,
        ambient=0.2,
        headlights=2.6,
        headlight_half_angle_deg=20.0,
        headlight_vertical_half_angle_deg=8.0,
        headlight_pitch_deg=3.0,
        lamps=1.5,
        lamp_spacing=25.0,
        lamp_offset=5.0,
        lamp_height=7.0,
        lamp_side="alternate",
        lamp_heads=True,
        bloom=1.2,
        bloom_radius=0.8,
    ),
}


@dataclass(frozen=True)
class BonnetOverlay:
    """The camera's own car in view: a static bonnet pasted over the bottom of every frame (derived
    data; KITTI's camera sees none, many dashcams do). Its top edge is highest at the frame's middle
    and falls towards the sides; the paint carries a soft reflection of the sky and a fine texture
    (dust, clear coat), both fixed to the car, and a bright line just below the edge. Only sensor
    noise changes from frame to frame. Sizes are shares of the frame, so any resolution gets the
    same body."""

    height: float = 0.135  # share of the frame's height the body covers at its middle
    curve: float = 0.6  # how far its edge falls at the frame's sides, × the middle height
    paint: float = 40.0  # grey level of the paint at its edge ...
    shade: float = 25.0  # ... brighter by this at the frame's bottom
    reflection: float = 60.0  # amplitude of the blurred sky reflection, grey levels per unit noise
    reflection_blur: float = 0.005  # its blur σ, × the frame's width
    texture: float = 6.0  # amplitude of the fine texture (a 1 px blur of white noise)
    highlight: float = 40.0  # the bright line below the edge ...
    highlight_width: float = 0.008  # ... σ × the frame's height, its centre 2 σ below the edge
    noise: float = 1.5  # sensor noise on the body, grey levels (σ), fresh each frame

    def layer(self, shape: tuple[int, int], seed: int) -> tuple[np.ndarray, np.ndarray]:
        """The body's pixels ``mask`` (H, W) bool and its noise-free grey levels (H, W) float32, the
        same for every frame of a sequence of frames of ``shape`` made with ``seed``."""
        H, W = shape
        rng = np.random.default_rng(seed)
        x = np.linspace(-1.0, 1.0, W)
        top = H * (1.0 - self.height) + H * self.height * self.curve * x**2
        below = np.arange(H, dtype=np.float64)[:, None] - top[None, :]
        mask = below >= 0
        noise = lambda sigma: cv2.GaussianBlur(rng.normal(0, 1, (H, W)).astype(np.float32), (0, 0), sigma)  # noqa: E731
        band = self.highlight_width * H
        body = (
            self.paint
            + self.shade * np.clip(below, 0, None) / (H * self.height)
            + self.reflection * noise(self.reflection_blur * W)
            + self.texture * noise(1.0)
            + self.highlight * np.exp(-(((below - 2.0 * band) / band) ** 2))
        )
        return mask, np.clip(body, 0, 255).astype(np.float32)

    def apply(self, image: np.ndarray, rng: np.random.Generator, layer: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """(H, W) uint8 → the frame with the body of ``layer`` (:meth:`layer`) over it; one normal
        draw of the image's size from ``rng``."""
        mask, body = layer
        noisy = body + rng.normal(0, self.noise, body.shape)
        out = image.astype(np.float32)
        out[mask] = noisy[mask]
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _recipe_of(folder: Path) -> dict | None:
    """How ``folder`` was made (its ``variant.json`` without the lamp positions), None if unknown."""
    try:
        meta = json.loads((folder / "variant.json").read_text())
    except (OSError, ValueError):
        return None
    meta.pop("lamps_world", None)
    return meta


def write_kitti_variant(
    src: str | os.PathLike,
    out: str | os.PathLike,
    scale: float = 0.5,
    night: NightEffect | None = None,
    seed: int = 0,
    overwrite: bool = False,
    bonnet: BonnetOverlay | None = None,
) -> Path:
    """Write a resized (and optionally night, and optionally with a ``bonnet`` in view) copy of a
    KITTI sequence in the KITTI layout (the bonnet is pasted on before the night effect: it is
    part of the scene).

    ``out`` gets ``image_0/``, ``calib.txt`` (P0 scaled), ``times.txt``, ``poses.txt`` and
    ``variant.json`` (how it was made); it is built in a temporary folder and renamed, so it
    either exists complete or not at all; an existing ``out`` is reused only when its
    ``variant.json`` records the same source, scale, seed and effect. The night effect gets the resized intrinsics and,
    for street lamps, each frame's ground-truth pose and lamps placed once along the whole
    trajectory. Same inputs and ``seed`` → the same bytes.
    """
    reader = ResizedReader(KittiReader(src), scale)
    out = Path(out)
    recipe = {
        "source": str(src),
        "scale": float(scale),
        "seed": int(seed),
        "data": "real" if night is None and bonnet is None else "derived",
        "night": None if night is None else dataclasses.asdict(night),
    }
    if bonnet is not None:  # only then: the recipes of folders made before bonnets existed still match
        recipe["bonnet"] = dataclasses.asdict(bonnet)
    if out.exists() and not overwrite and _recipe_of(out) == recipe:
        return out  # made the same way: reused (another effect or scale is rebuilt)
    lamps = None
    if night is not None and night.needs_lamps:
        if reader.poses is None:
            raise InputError(
                Path(src),
                "this derived night places street lamps along the ground truth, and the sequence has no poses",
            )
        lamps = night.place_lamps(reader.poses)
    with atomic_dir(out) as tmp:
        K = reader.intrinsics
        rng = np.random.default_rng(seed)
        body = None if bonnet is None else bonnet.layer((K.height, K.width), seed)

        def frames():
            for i in range(len(reader)):
                img = reader.read_image(i)
                if bonnet is not None and body is not None:
                    img = bonnet.apply(img, rng, body)
                if night is not None:
                    pose = None if reader.poses is None else reader.poses[i]
                    img = night.apply(img, rng, K=K, pose=pose, lamps=lamps)
                yield img

        write_kitti_layout(tmp, frames(), K.K, reader.timestamps, reader.poses)
        meta = {**recipe, "lamps_world": None if lamps is None else np.round(lamps, 6).tolist()}
        (tmp / "variant.json").write_text(json.dumps(meta, indent=2) + "\n")
    return out


def write_kitti_layout(
    folder: str | os.PathLike,
    frames: Iterable[np.ndarray],
    K: np.ndarray,
    timestamps: np.ndarray,
    poses: np.ndarray | None,
) -> Path:
    """A sequence in KITTI's layout in ``folder`` (made if missing): ``frames`` (H, W) uint8 as
    ``image_0/000000.png`` …, ``K`` (3, 3) as calib.txt's P0, ``timestamps`` (N,) s as times.txt and
    ``poses`` (N, 4, 4) camera-to-world as poses.txt (None: no ground truth). What a derived
    sequence is written as; the caller makes it atomic (``write_kitti_variant``: a temporary folder)."""
    folder = Path(folder)
    (folder / "image_0").mkdir(parents=True, exist_ok=True)
    for i, img in enumerate(frames):
        cv2.imwrite(str(folder / "image_0" / f"{i:06d}.png"), img)
    P = np.zeros((3, 4))
    P[:, :3] = np.asarray(K, np.float64)
    (folder / "calib.txt").write_text("P0: " + " ".join(f"{v:.12e}" for v in P.ravel()) + "\n")
    (folder / "times.txt").write_text("".join(f"{t:.6e}\n" for t in timestamps))
    if poses is not None:
        write_kitti(folder / "poses.txt", poses)
    return folder
