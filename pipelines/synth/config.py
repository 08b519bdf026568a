"""Renderer configuration: typed dataclasses, read from the YAML presets in ``configs/synth/`` by
:mod:`.presets`.

Every number the renderer uses lives here, so a preset (or a test) can change it. A
configuration is validated once, up front, so bad values fail before anything is written.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from enum import Enum
from typing import Annotated, Literal

import numpy as np

from pairvo import configs
from pairvo.core.config import Range, check_ranges, fingerprint, to_plain
from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M
from pairvo.core.errors import FieldError
from pairvo.core.limits import CAMERA_HEIGHT, FPS

from ..readers import CameraIntrinsics

#: Bumped whenever the same config and seed would give different bytes.
GENERATOR_VERSION = "pairvo-synth-4"

#: Real KITTI ground truth that drives the synthetic cameras (read-only, never copied).
DEFAULT_KITTI_POSES = configs.checkout_root().parent / "shared" / "data" / "kitti" / "gt_poses"
#: real handheld motion: the TUM RGB-D fr1/xyz ground truth (a camera moved by hand, 1 cm and 0.5° a frame at 30 Hz)
DEFAULT_TUM_POSES = (
    configs.checkout_root().parent / "shared" / "data" / "trajectories" / "freiburg1_xyz-groundtruth.txt"
)


class Split(str, Enum):
    TRAIN = "train"
    VAL = "val"
    TEST = "test"


class TrajectorySource(str, Enum):
    KITTI = "kitti"  # windows of the real KITTI ground truth, time-scaled to the speed range
    PROCEDURAL = "procedural"  # smooth random curvature and speed profiles
    MIXED = "mixed"  # each sequence draws one of the two
    TUM = "tum"  # a TUM RGB-D ground truth's real (handheld) motion, from tum_file at tum_start


class Motion(str, Enum):
    """What the procedural trajectory does (:func:`pairvo.pipelines.synth.trajectory.procedural_window`)."""

    DRIVE = "drive"  # smooth random speed within [speed_min, speed_max] (the default)
    STOP_AND_GO = "stop_and_go"  # cruise, brake to a standstill, stand, pull away from rest, again
    CREEP = "creep"  # a queue: creep_speed with stops
    JUNCTION_TURN = "junction_turn"  # stand, pull away, a tight turn at a junction, drive on
    PAN_IN_PLACE = "pan_in_place"  # no translation at all: sinusoidal yaw and pitch about the optical centre


class Layout(str, Enum):
    ROAD = "road"  # carriageway with lanes, kerbs, verges, roadside buildings
    PARK = "park"  # narrow paved path, lawns, dense trees, hedges, low buildings


class Lighting(str, Enum):
    DAY = "day"
    NIGHT = "night"


#: the ranges the sections declare (a list field's range holds for each of its numbers)
Positive = Annotated[float, Range(gt=0)]
NonNegative = Annotated[float, Range(ge=0)]
Fraction = Annotated[float, Range(ge=0, le=1)]
Pixels = Annotated[int, Range(ge=1, unit="px", why="a resolution is positive")]
TAPS = Range(ge=1, le=16, unit="taps")
MOUNT_ANGLE = Range(ge=-45, le=45, unit="degrees")
#: a [lo, hi] range of positive / non-negative numbers (lo <= hi: :meth:`SynthConfig.validate`)
PositiveSpan = Annotated[tuple[float, float], Range(gt=0)]
NonNegativeSpan = Annotated[tuple[float, float], Range(ge=0)]


@dataclass(frozen=True)
class CameraConfig:
    """KITTI-like camera 0 (numbers of KITTI 00-02 ``P0``) and its mounting."""

    fx: Positive = 718.856
    fy: Positive = 718.856
    cx: float = 607.1928
    cy: float = 185.2157
    width: Pixels = 1241
    height: Pixels = 376
    downscale: Positive = 2.0  # output = full size / downscale (intrinsics scaled with it)
    #: camera height above the road surface (the fixed mount, used without a range)
    height_m: Annotated[float, CAMERA_HEIGHT] = DEFAULT_CAMERA_HEIGHT_M
    #: per-sequence camera mount, drawn uniformly from the sequence's seed: height above the road (m; empty:
    #: ``height_m``) and a fixed pitch (+: nose up) and roll of the camera on the vehicle body (degrees;
    #: on top of the trajectory's vibration). Equal ends give a fixed mount.
    height_m_range: Annotated[tuple[float, ...], CAMERA_HEIGHT] = ()
    mount_pitch_deg_range: Annotated[tuple[float, float], MOUNT_ANGLE] = (0.0, 0.0)
    mount_roll_deg_range: Annotated[tuple[float, float], MOUNT_ANGLE] = (0.0, 0.0)
    fps: Annotated[float, FPS] = 10.0  # 1e-300 asked numpy for an array of 1e300 samples
    supersample: Annotated[int, Range(ge=1)] = 1  # render at this multiple and area-average down (costly anti-aliasing)
    #: samples per pixel (edge anti-aliasing; ids and depth resolved per sample). llvmpipe shades every
    #: sample, so 4 costs ~3x the frame; the presets use 1 and a lens PSF (photometry.psf_sigma)
    msaa: Literal[1, 2, 4, 8] = 1
    #: most trilinear taps per fragment along a grazing footprint (hand-made anisotropic filtering)
    ground_aniso: Annotated[int, TAPS] = 4
    object_aniso: Annotated[int, TAPS] = 1
    near: Positive = 0.3
    far: Positive = 1500.0

    def intrinsics(self) -> CameraIntrinsics:
        """Intrinsics of the written images (after ``downscale``)."""
        return CameraIntrinsics(self.fx, self.fy, self.cx, self.cy, self.width, self.height).scaled(
            1.0 / self.downscale
        )

    def draw_mount(self, seed: int) -> CameraMount:
        """The camera mount of the sequence with scene seed ``seed``: the same seed and ranges always give
        the same numbers (an own random stream, so nothing else a sequence draws changes with it)."""
        rng = np.random.default_rng([int(seed), 41])
        lo, hi = self.height_m_range if len(self.height_m_range) == 2 else (self.height_m, self.height_m)

        def draw(a, b):
            return float(a) if a == b else float(rng.uniform(a, b))

        return CameraMount(draw(lo, hi), draw(*self.mount_pitch_deg_range), draw(*self.mount_roll_deg_range))


@dataclass(frozen=True)
class CameraMount:
    """One sequence's camera mount: height above the road (m), pitch (+: optical axis tilted up) and roll
    (+: the camera's x axis dips towards +y, down) relative to the vehicle body."""

    height_m: float
    pitch_deg: float = 0.0
    roll_deg: float = 0.0

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) body-from-camera rotation: camera pose = body pose · [R 0; 0 1] (the same centre).

        Pitch turns about the camera's x axis with the same sign as the trajectories' climb (a positive
        angle tilts the forward axis towards −y, up), roll about its z axis.
        """
        p, r = np.deg2rad(self.pitch_deg), np.deg2rad(self.roll_deg)
        cp, sp, cr, sr = np.cos(p), np.sin(p), np.cos(r), np.sin(r)
        rx = np.array([[1.0, 0, 0], [0, cp, -sp], [0, sp, cp]])
        rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1.0]])
        return rx @ rz

    def to_dict(self) -> dict:
        return {"height_m": self.height_m, "pitch_deg": self.pitch_deg, "roll_deg": self.roll_deg}


@dataclass(frozen=True)
class TrajectoryConfig:
    source: TrajectorySource = TrajectorySource.KITTI
    kitti_dir: str = str(DEFAULT_KITTI_POSES)
    speed_min: Positive = 8.0  # m/s; KITTI windows are time-scaled so their mean speed lies in range
    speed_max: float = 25.0
    min_kitti_speed: float = 2.0  # windows slower than this on average are skipped (standing still)
    #: frames of KITTI sequences no synthetic window may touch: our real test clip (06, 0..50) + margin
    exclude: tuple[tuple[str, int, int], ...] = (("06", 0, 60),)
    #: each KITTI sequence is cut into train | val | test by these fractions of its length
    split_fractions: Annotated[tuple[float, float, float], Range(gt=0)] = (0.7, 0.15, 0.15)
    #: source tum: the ground-truth file (TUM format: timestamp, position, quaternion of the camera's optical
    #: axes) and the seconds into it where a sequence starts; its motion is played at the camera's fps
    tum_file: str = str(DEFAULT_TUM_POSES)
    tum_start: Annotated[float, Range(ge=0, unit="s")] = 0.0
    # procedural generator
    curvature_max: float = 0.01  # 1/m
    curvature_length: float = 80.0  # m, correlation length of the curvature profile
    turn_rate: float = 0.004  # sharp turns per metre
    turn_curvature: float = 0.03  # 1/m during a sharp turn
    speed_time: float = 8.0  # s, correlation time of the speed profile
    grade_max: float = 0.03  # road grade (rise/run)
    vibration_deg: float = 0.05  # pitch/roll jitter of the body (std, degrees); scaled to 0 below 1 m/s
    grade_length: Annotated[float, Range(gt=0, unit="m")] = 60.0  # m, correlation length of the random grade
    #: the road's grade as [[s_m, grade], ...] over the camera's arc length, piecewise linear (a vertical
    #: curve: the grade changes linearly; held beyond the ends); empty: the random grade above
    grade_profile: tuple[tuple[float, Annotated[float, Range(ge=-0.2, le=0.2, unit="(rise/run)")]], ...] = ()
    #: the road's cross-slope (banking) as [[s_m, degrees], ...] (+: the right side lower), piecewise linear;
    #: the body rolls with it and the camera stays mount-height above the road along its normal
    bank_profile: tuple[tuple[float, Annotated[float, Range(ge=-10, le=10, unit="degrees")]], ...] = ()
    # motions (procedural source): what the speed and heading do
    motion: Motion = Motion.DRIVE
    #: each sequence draws its motion from its seed with these weights, [[motion, weight], ...]; empty: ``motion``
    motion_mix: tuple[tuple[str, NonNegative], ...] = ()
    stop_speed: PositiveSpan = (6.0, 12.0)  # m/s, cruising between stops (and after a junction turn)
    stop_decel: PositiveSpan = (1.5, 3.0)  # m/s², braking to a stop
    stop_time: NonNegativeSpan = (2.0, 4.0)  # s standing still at each stop
    pull_away_accel: PositiveSpan = (1.0, 2.5)  # m/s², pulling away from rest
    cruise_time: NonNegativeSpan = (3.0, 8.0)  # s between a pull-away and the next brake
    creep_speed: PositiveSpan = (0.2, 2.0)  # m/s, the top speed of each creep in a queue
    creep_accel: PositiveSpan = (0.3, 1.0)  # m/s², a creep's acceleration and braking
    #: a junction turn (left or right, drawn)
    turn_angle_deg: Annotated[tuple[float, float], Range(gt=0, le=180, unit="degrees")] = (80.0, 95.0)
    turn_radius: PositiveSpan = (6.0, 10.0)  # m
    turn_speed: PositiveSpan = (2.0, 5.0)  # m/s through the turn
    pan_yaw_rate_deg: NonNegativeSpan = (0.5, 2.0)  # peak yaw per frame of a pan in place
    #: pitch amplitude of a pan in place
    pan_pitch_deg: Annotated[tuple[float, float], Range(ge=0, le=30, unit="degrees")] = (1.0, 4.0)
    pan_period: PositiveSpan = (4.0, 8.0)  # s, period of the pan's yaw (pitch: 1.7x it)

    @property
    def uses_motions(self) -> bool:
        """Whether any sequence does something other than :attr:`Motion.DRIVE`."""
        return self.motion is not Motion.DRIVE or any(Motion(m) is not Motion.DRIVE for m, _ in self.motion_mix)

    def draw_motion(self, seed: int) -> Motion:
        """The motion of the sequence with scene seed ``seed``: ``motion``, or a draw from ``motion_mix``
        (an own random stream, so nothing else a sequence draws changes with it)."""
        if not self.motion_mix:
            return self.motion
        weights = np.array([float(w) for _, w in self.motion_mix])
        k = int(np.random.default_rng([int(seed), 47]).choice(len(weights), p=weights / weights.sum()))
        return Motion(self.motion_mix[k][0])

    def validate(self) -> None:
        """The checks across the trajectory's fields (each field's own range: its declaration). A
        :class:`~pairvo.core.errors.FieldError` names the key as ``trajectory.<key>``."""
        check_ranges(self)
        known = ", ".join(m.value for m in Motion)
        for entry in self.motion_mix:
            if len(entry) != 2 or entry[0] not in {m.value for m in Motion} or not _finite(entry[1]) or entry[1] < 0:
                raise FieldError(
                    "motion_mix",
                    f"entries must be [motion, weight >= 0] with a motion of {known}, got {list(entry)!r}",
                )
        if self.motion_mix and sum(w for _, w in self.motion_mix) <= 0:
            raise FieldError("motion_mix", "needs a positive weight")
        if self.uses_motions and self.source in (TrajectorySource.KITTI, TrajectorySource.TUM):
            raise FieldError(
                "motion" if self.motion is not Motion.DRIVE else "motion_mix",
                "asks for motions other than drive, which are procedural; "
                "use trajectory.source: procedural or mixed (its drives keep KITTI windows)"
                + ("; a tum source plays its file's own motion" if self.source is TrajectorySource.TUM else ""),
            )
        for name in SPANS:
            v = getattr(self, name)
            if not v[0] <= v[1]:
                raise FieldError(name, f"must be [lo, hi] with lo <= hi, got {list(v)!r}")
        if not self.speed_min <= self.speed_max:
            raise FieldError("speed_max", f"must be at least speed_min ({self.speed_min}), got {self.speed_max}")
        for name in ("grade_profile", "bank_profile"):
            points = getattr(self, name)
            if any(b[0] <= a[0] for a, b in zip(points, points[1:])):
                raise FieldError(
                    name, f"must be [[s_m, value], ...] with s increasing, got {[list(p) for p in points]!r}"
                )


#: the trajectory's [lo, hi] fields
SPANS = (
    "stop_speed",
    "stop_decel",
    "pull_away_accel",
    "creep_speed",
    "creep_accel",
    "turn_radius",
    "turn_speed",
    "pan_period",
    "turn_angle_deg",
    "stop_time",
    "cruise_time",
    "pan_yaw_rate_deg",
    "pan_pitch_deg",
)


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and bool(np.isfinite(x))


@dataclass(frozen=True)
class SceneConfig:
    layout: Layout = Layout.ROAD
    lane_width: float = 3.5
    lanes_left: int = 2  # lanes left of the ego lane (overtaking + oncoming)
    lanes_right: int = 0  # e.g. a parking lane
    shoulder: float = 2.0  # paved shoulder / sidewalk beyond the outer lane edges
    ground_extent: float = 220.0  # m either side of the path with ground geometry
    tile_size: float = 64.0
    tile_step: float = 4.0
    ground_macro: Fraction = 0.0  # strength (0..1) of the 23 m ground variation layer multiplied into the ground
    object_macro: Fraction = 0.0  # strength (0..1) of the same layer on static objects, from a random place each
    view_radius: float = 350.0  # geometry farther than this from the camera is not drawn
    chunk_length: float = 40.0  # m of path per chunk of static objects
    buildings_per_100m: float = 1.5  # per side
    building_setback: tuple[float, float] = (6.0, 30.0)
    building_size: tuple[float, float] = (8.0, 25.0)
    building_height: tuple[float, float] = (5.0, 15.0)
    trees_per_100m: float = 6.0
    tree_setback: tuple[float, float] = (2.0, 25.0)
    tree_height: tuple[float, float] = (5.0, 11.0)
    poles_per_100m: float = 3.0
    signs_per_100m: float = 0.8
    parked_cars_per_100m: float = 0.5  # per parking side, in rows of parked_car_row cars
    parked_car_sides: Literal[1, 2] = 1  # 1: along the right road edge; 2: along both
    #: lateral place of a parked car's centre line beyond the road edge (m): positive on the shoulder,
    #: negative inside a (parking) lane; never over a driven lane
    parked_car_offset: tuple[float, float] = (1.1, 1.4)
    #: cars per row (bumper to bumper, 5-6.5 m apart)
    parked_car_row: Annotated[tuple[int, int], Range(ge=1)] = (1, 1)
    kerb_height: NonNegative = 0.0  # m; a kerb step along the outer shoulder edges (0 = none, a painted line)
    kerb_width: Positive = 0.25
    walls_per_100m: float = 1.0
    # close roadside clutter: runs along the verge, starting roadside_setback beyond the kerb (per side)
    low_walls_per_100m: float = 0.0
    low_wall_height: tuple[float, float] = (0.4, 1.1)
    hedges_per_100m: float = 0.0
    hedge_height: tuple[float, float] = (0.8, 1.8)
    roadside_run_length: tuple[float, float] = (4.0, 16.0)
    roadside_setback: tuple[float, float] = (0.2, 2.5)
    delineators_per_100m: float = 0.0  # white roadside marker posts with a dark band, at the verge edge
    fences_per_100m: float = 0.0  # post-and-rail fence runs beyond the verge
    fence_setback: tuple[float, float] = (1.0, 6.0)
    bushes_per_100m: float = 0.0  # clumps of shrubs beside the verge (close-range structure)
    bush_setback: tuple[float, float] = (0.3, 5.0)
    bush_size: tuple[float, float] = (0.6, 1.8)  # m, diameter of one shrub
    far_features_per_100m: float = 3.0  # big distant hills / tree lines
    far_distance: tuple[float, float] = (120.0, 200.0)
    # moving traffic (per km of path)
    cars_oncoming_per_km: float = 12.0
    cars_same_per_km: float = 8.0
    car_speed: tuple[float, float] = (8.0, 25.0)
    pedestrians_per_km: float = 0.0
    cyclists_per_km: float = 0.0
    pedestrian_speed: tuple[float, float] = (0.8, 1.6)
    cyclist_speed: tuple[float, float] = (3.0, 6.0)
    moving_objects: bool = True
    #: cars crossing in front of the ego car while it stands at a stop (per stop, Poisson), on a cross road
    #: ``crossing_distance`` m ahead of where it stands
    crossing_cars_per_stop: NonNegative = 0.0
    crossing_distance: Annotated[float, Range(ge=4, unit="m", why="clear of the ego car")] = 9.0
    #: the asphalt texture's mean albedo and contrast (1 = the texture's own): dark, low-texture asphalt
    asphalt_albedo: Annotated[float, Range(gt=0, lt=1)] = 0.32
    asphalt_contrast: Annotated[float, Range(ge=0, le=2)] = 1.0


@dataclass(frozen=True)
class PhotometryConfig:
    lighting: Lighting = Lighting.DAY
    sun_elevation_deg: float = 40.0
    sun_azimuth_deg: float = 30.0
    sun: float = 0.75
    ambient: float = 0.45
    sky: float = 0.85  # sky brightness (linear, 0..1)
    haze_distance: float = 900.0  # m; distance at which haze reaches 63 %
    exposure: float = 1.0
    gamma: float = 2.2
    noise_read: float = 0.6  # read noise, DN (8-bit) at unit gain
    noise_shot: float = 0.02  # shot-noise variance per DN of signal
    gain: float = 1.0
    black_level: float = 0.0  # crush: linear values below this go to black
    contrast: float = 1.0
    motion_blur: float = 0.0  # shutter time as a fraction of the frame interval
    #: lens blur (Gaussian PSF std, pixels; 0 = none): a real lens is never a point sampler, and it softens
    #: the geometric edges of one-sample-per-pixel rendering (object ids are dilated by the same 3×3 support)
    psf_sigma: Annotated[float, Range(ge=0, le=1, unit="pixels", why="a 3x3 kernel")] = 0.0
    # night
    headlight: float = 60.0  # intensity (linear units × m²)
    headlight_cone_deg: float = 22.0
    lamp: float = 120.0
    lamp_spacing: float = 30.0
    lamp_height: float = 6.0
    max_lamps: int = 12
    bloom: float = 0.0  # share of over-exposed light spread into a halo
    #: per-sequence lighting "from dusk to deep night" (night lighting only; empty: off, the fixed values
    #: above): a dusk level u drawn uniformly in [lo, hi] within [0, 1] from the sequence's seed. u = 0 is
    #: the values above (deep night), u = 1 the dusk_* ends: linear ambient and sky radiance rise
    #: log-linearly towards them and the gain falls the same way (a camera at dusk needs less of it).
    dusk_range: Annotated[tuple[float, ...], Range(ge=0, le=1)] = ()
    dusk_ambient: float = 0.15  # civil dusk on a road: the sky still lights the scene
    dusk_sky: float = 0.3
    dusk_gain: float = 1.5

    def draw_lighting(self, seed: int) -> LightingLevel | None:
        """The lighting level of the sequence with scene seed ``seed`` (None with the draw off): the
        same seed and range always give the same level (an own random stream, so nothing else a
        sequence draws changes with it)."""
        if not self.dusk_range:
            return None
        lo, hi = (float(x) for x in self.dusk_range)
        u = lo if lo == hi else float(np.random.default_rng([int(seed), 43]).uniform(lo, hi))

        def log_lerp(night: float, dusk: float) -> float:
            return float(night ** (1.0 - u) * dusk**u)  # exactly ``night`` at u = 0, ``dusk`` at u = 1

        return LightingLevel(
            u,
            log_lerp(self.ambient, self.dusk_ambient),
            log_lerp(self.sky, self.dusk_sky),
            log_lerp(self.gain, self.dusk_gain),
        )

    def lit(self, level: LightingLevel | None) -> PhotometryConfig:
        """This photometry with ``level``'s ambient, sky and gain (itself when ``level`` is None)."""
        if level is None:
            return self
        return dataclasses.replace(self, ambient=level.ambient, sky=level.sky, gain=level.gain)


#: the keys of the per-sequence lighting draw, left out of ``SynthConfig.to_dict`` while it is off
DUSK_KEYS = ("dusk_range", "dusk_ambient", "dusk_sky", "dusk_gain")
#: the trajectory keys of the motions, left out of ``SynthConfig.to_dict`` while every sequence drives
MOTION_KEYS = tuple(f.name for f in dataclasses.fields(TrajectoryConfig))[
    [f.name for f in dataclasses.fields(TrajectoryConfig)].index("motion") :
]
#: the keys of a TUM source, left out of ``to_dict`` for the others
TUM_KEYS = ("tum_file", "tum_start")
#: keys added after renders were keyed by fingerprint: left out of ``to_dict`` while they have these
#: values (they change nothing rendered), so such a config keeps the fingerprint it had before them
LATE_DEFAULTS: dict[str, dict[str, object]] = {
    "trajectory": {"grade_length": 60.0, "grade_profile": [], "bank_profile": []},
    "scene": {"crossing_cars_per_stop": 0.0, "asphalt_albedo": 0.32, "asphalt_contrast": 1.0},
}


@dataclass(frozen=True)
class LightingLevel:
    """One sequence's drawn lighting: the dusk level u (0 = the preset's deep night, 1 = dusk) and the
    photometry it gives: linear ambient and sky radiance (0..1) and the sensor gain."""

    dusk_level: float
    ambient: float
    sky: float
    gain: float

    def to_dict(self) -> dict:
        return {"dusk_level": self.dusk_level, "ambient": self.ambient, "sky": self.sky, "gain": self.gain}


@dataclass(frozen=True)
class SynthConfig:
    scenario: str
    camera: CameraConfig = field(default_factory=CameraConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    photometry: PhotometryConfig = field(default_factory=PhotometryConfig)

    def to_dict(self) -> dict:
        """JSON-ready mapping (enums as their values, tuples as lists): what ``scene.json`` records.

        With the lighting draw off its keys are left out (they change nothing rendered), so such a
        config keeps the dict and fingerprint it had before the draw existed."""
        plain = to_plain(self)
        if not self.photometry.dusk_range:
            for key in DUSK_KEYS:
                del plain["photometry"][key]
        if not self.trajectory.uses_motions:
            for key in MOTION_KEYS:
                del plain["trajectory"][key]
        if self.trajectory.source is not TrajectorySource.TUM:  # added later; they change nothing otherwise
            for key in TUM_KEYS:
                del plain["trajectory"][key]
        if self.scene.crossing_cars_per_stop == 0:
            del plain["scene"]["crossing_distance"]
        for section, defaults in LATE_DEFAULTS.items():
            for key, default in defaults.items():
                if plain[section][key] == default:
                    del plain[section][key]
        return plain

    def fingerprint(self) -> str:
        """16 hex digits over the configuration and generator version (keys finished output)."""
        return fingerprint({"config": self.to_dict(), "generator": GENERATOR_VERSION}, digits=16)

    def validate(self) -> None:
        """The checks across fields and sections (each field's own range: its declaration, checked
        here too for a config made in code). A :class:`~pairvo.core.errors.FieldError` names its key
        with the section (``camera.far``); :func:`pairvo.pipelines.synth.presets.synth_config` puts it
        at that key's line of the preset."""
        for section in ("camera", "scene", "photometry", "trajectory"):
            try:
                check_ranges(getattr(self, section))
                if section == "trajectory":
                    self.trajectory.validate()
            except FieldError as exc:
                raise FieldError(f"{section}.{exc.key}", exc.what) from None
        c = self.camera
        w, h = round(c.width / c.downscale), round(c.height / c.downscale)
        if w <= 0 or h <= 0:
            raise FieldError("camera.downscale", f"{c.downscale} leaves a resolution of {w}x{h}")
        if len(c.height_m_range) not in (0, 2):
            raise FieldError("camera.height_m_range", f"must be [lo, hi] or empty, got {list(c.height_m_range)!r}")
        for name in ("height_m_range", "mount_pitch_deg_range", "mount_roll_deg_range"):
            v = getattr(c, name)
            if v and not v[0] <= v[1]:
                raise FieldError(f"camera.{name}", f"must be [lo, hi] with lo <= hi, got {list(v)!r}")
        if not c.far > c.near:
            raise FieldError("camera.far", f"must exceed camera.near ({c.near}), got {c.far}")
        self._validate_dusk()
        sc = self.scene
        if not sc.parked_car_row[0] <= sc.parked_car_row[1]:
            raise FieldError(
                "scene.parked_car_row", f"must be [lo, hi] with 1 <= lo <= hi, got {list(sc.parked_car_row)}"
            )
        for name in ("parked_car_offset", "low_wall_height", "hedge_height", "roadside_run_length", "roadside_setback"):
            v = getattr(sc, name)
            if not v[0] <= v[1]:
                raise FieldError(f"scene.{name}", f"must be [lo, hi] with lo <= hi, got {list(v)!r}")

    def _validate_dusk(self) -> None:
        """The per-sequence lighting draw: a range within [0, 1], night lighting, positive ends."""
        ph = self.photometry
        if not ph.dusk_range:
            return
        r = ph.dusk_range
        if not (len(r) == 2 and r[0] <= r[1]):
            raise FieldError("photometry.dusk_range", f"must be [lo, hi] with 0 <= lo <= hi <= 1, got {list(r)!r}")
        if ph.lighting is not Lighting.NIGHT:
            raise FieldError(
                "photometry.dusk_range",
                f"draws a night's lighting level: needs lighting: night, not {ph.lighting.value}",
            )
        for name in ("ambient", "sky", "gain", "dusk_ambient", "dusk_sky", "dusk_gain"):
            v = getattr(ph, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):  # log-linear in between
                raise FieldError(f"photometry.{name}", f"must be a positive finite number with dusk_range, got {v!r}")
