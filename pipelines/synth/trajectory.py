"""Camera trajectories for synthetic sequences: real KITTI windows and a procedural generator.

Both return camera-to-world poses (F, 4, 4) in KITTI camera axes (x right, y down, z forward)
with the first pose the identity, sampled at the camera rate. The world's gravity is +y
(the KITTI camera is mounted level, so its y axis is vertical to within a degree or two).
A procedural trajectory with a road profile (``grade_profile``, ``bank_profile``) keeps the world
exactly level instead: its first pose is at the origin, heading +z, with the road's pitch and roll
(the written poses are rebased to the first camera by :func:`mount_camera`, as every sequence's are).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pairvo.core.constants import KITTI_FRAME_INTERVAL_S
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.geometry import invert_pose, make_pose, matrix_to_rotvec, path_lengths, rotvec_to_matrix
from pairvo.core.trajectory_io import read_kitti_poses, read_tum

from .config import Motion, Split, TrajectoryConfig, TrajectorySource

logger = logging.getLogger("pairvo.synth")


@dataclass
class TrajectoryWindow:
    """Poses (F, 4, 4) plus where they came from (for ``scene.json``)."""

    poses: np.ndarray
    source: str
    info: dict
    #: the road's down normal (F, 3) under each pose (None: straight down, +y, the camera directly above
    #: its road point) and its cross-slope (F,) radians (+: right side lower); set by the road profiles
    road_normals: np.ndarray | None = None
    bank: np.ndarray | None = None


def interpolate_poses(poses: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Poses at fractional indices ``t`` (M,): linear in position, geodesic in rotation.

    ``poses``: (N, 4, 4); ``t`` within [0, N−1]. Returns (M, 4, 4).
    """
    t = np.asarray(t, dtype=np.float64)
    i0 = np.clip(np.floor(t).astype(int), 0, len(poses) - 2)
    a = (t - i0)[:, None]
    A, B = poses[i0], poses[i0 + 1]
    dR = np.swapaxes(A[:, :3, :3], 1, 2) @ B[:, :3, :3]
    R = A[:, :3, :3] @ rotvec_to_matrix(matrix_to_rotvec(dR) * a)
    p = A[:, :3, 3] * (1 - a) + B[:, :3, 3] * a
    return make_pose(R, p)


def rebase(poses: np.ndarray) -> np.ndarray:
    """Express poses relative to the first one, so that the first is exactly the identity (and so is every
    pose bit-identical to it: a camera standing at the start)."""
    out = invert_pose(poses[0])[None] @ poses
    out[(poses == poses[0]).all(axis=(1, 2))] = np.eye(4)
    return out


def split_ranges(n_frames: int, seq: str, split: Split, conf: TrajectoryConfig) -> list[tuple[int, int]]:
    """Frame ranges [a, b] (inclusive) of one KITTI sequence that ``split`` may use.

    Each sequence is cut by ``split_fractions`` into train | val | test, so windows of
    different splits can never share a frame; excluded ranges are cut out of every split.
    """
    f = np.asarray(conf.split_fractions, dtype=np.float64)
    edges = np.round(np.concatenate([[0], np.cumsum(f / f.sum())]) * n_frames).astype(int)
    k = list(Split).index(split)
    lo, hi = int(edges[k]), int(edges[k + 1]) - 1
    ranges = [(lo, hi)]
    for ex_seq, ex_a, ex_b in conf.exclude:
        if str(ex_seq) != seq:
            continue
        nxt = []
        for a, b in ranges:
            if ex_b < a or ex_a > b:
                nxt.append((a, b))
                continue
            if a < ex_a:
                nxt.append((a, ex_a - 1))
            if ex_b < b:
                nxt.append((ex_b + 1, b))
        ranges = nxt
    return [(a, b) for a, b in ranges if b > a]


def load_kitti_library(kitti_dir: str | Path) -> dict[str, np.ndarray]:
    """All ``NN.txt`` ground-truth files of ``kitti_dir`` → {"NN": poses (N, 4, 4)}.

    Every file is validated (a NaN, a bad row) and named in the error.
    """
    root = Path(kitti_dir)
    if not root.is_dir():
        raise InputError(
            root,
            "KITTI ground-truth pose folder does not exist "
            "(set trajectory.kitti_dir, or trajectory.source: procedural)",
        )
    files = sorted(root.glob("*.txt"))
    if not files:
        raise InputError(root, "no KITTI pose files (NN.txt) in folder")
    return {p.stem: read_kitti_poses(p) for p in files}


def kitti_window(
    library: dict[str, np.ndarray],
    frames: int,
    split: Split,
    conf: TrajectoryConfig,
    fps: float,
    rng: np.random.Generator,
) -> TrajectoryWindow:
    """A window of real KITTI motion, time-scaled so that its mean speed is in the speed range.

    The target speed is drawn uniformly from [speed_min, speed_max]; the window covers the
    KITTI arc length that takes at that speed, and output frame j sits at the fractional KITTI
    index where that arc length is reached at constant time scale.
    """
    duration = (frames - 1) / fps
    candidates = []
    for seq, poses in sorted(library.items()):
        for a, b in split_ranges(len(poses), seq, split, conf):
            candidates.append((seq, a, b))
    if not candidates:
        raise ConfigError(f"no KITTI frames are left for split {split.value} after exclusions")
    weights = np.array([b - a + 1 for _, a, b in candidates], dtype=np.float64)
    for _ in range(400):
        seq, a, b = candidates[rng.choice(len(candidates), p=weights / weights.sum())]
        poses = library[seq]
        target = rng.uniform(conf.speed_min, conf.speed_max)
        start = int(rng.integers(a, b))
        s = path_lengths(poses[start : b + 1])
        # KITTI frames are 0.1 s apart: mean KITTI speed over the needed window decides the time scale
        need = target * duration
        if s[-1] < need * 0.05:
            continue
        # grow the window in KITTI frames until the time-scaled mean speed is the target
        for n_k in range(2, len(s)):
            v_kitti = s[n_k - 1] / ((n_k - 1) * KITTI_FRAME_INTERVAL_S)
            scale = target / max(v_kitti, 1e-9)  # KITTI seconds per output second
            if (n_k - 1) * KITTI_FRAME_INTERVAL_S >= duration * scale:
                break
        else:
            continue
        if v_kitti < conf.min_kitti_speed:
            continue
        kitti_idx = start + np.arange(frames) * (scale * 10.0 / fps)
        if kitti_idx[-1] > b:
            continue
        out = rebase(interpolate_poses(poses, kitti_idx))
        return TrajectoryWindow(
            out,
            f"kitti:{seq} frames {kitti_idx[0]:.1f}..{kitti_idx[-1]:.1f}",
            {
                "kitti_sequence": seq,
                "kitti_start": float(kitti_idx[0]),
                "kitti_end": float(kitti_idx[-1]),
                "time_scale": float(scale),
                "mean_speed": float(path_lengths(out)[-1] / max(duration, 1e-9)),
            },
        )
    raise ConfigError(
        f"no KITTI window of {frames} frames at {conf.speed_min}-{conf.speed_max} m/s fits "
        f"split {split.value}; use fewer frames or trajectory.source: procedural/mixed"
    )


def tum_window(path: str | Path, frames: int, fps: float, start: float = 0.0) -> TrajectoryWindow:
    """A camera moved as a TUM RGB-D recording's ground truth moved (real handheld motion): its poses
    at ``start`` + j / ``fps`` seconds after the file's first stamp, j < ``frames``, interpolated
    (linear in position, geodesic in rotation: :func:`interpolate_poses`) and rebased to the first.
    The file's camera axes are optical (x right, y down, z forward), as KITTI's; the recording's
    gravity is not in it, so the scene's world is level along the first camera's heading.
    ConfigError when the file is shorter than the window."""
    traj = read_tum(path)
    assert traj.timestamps is not None  # read_tum always gives them
    t = traj.timestamps - traj.timestamps[0]
    want = start + np.arange(frames) / fps
    if want[-1] > t[-1]:
        raise ConfigError(
            f"{path}: its poses cover {t[-1]:.1f} s; {frames} frames at {fps:g} frames/s from "
            f"{start:g} s need {want[-1]:.1f} s (fewer frames, or an earlier trajectory.tum_start)"
        )
    poses = rebase(interpolate_poses(traj.poses, np.interp(want, t, np.arange(len(t)))))
    duration = (frames - 1) / fps
    info = {"motion": "handheld", "tum_file": Path(path).name, "tum_start": float(start)}
    info["mean_speed"] = float(path_lengths(poses)[-1] / max(duration, 1e-9))
    return TrajectoryWindow(poses, f"tum:{Path(path).name} {start:.2f}..{want[-1]:.2f} s", info)


def _smooth_noise(rng: np.random.Generator, n: int, corr: float) -> np.ndarray:
    """Zero-mean unit-variance noise (n,) smoothed with a Gaussian of ``corr`` samples."""
    pad = int(3 * corr) + 1
    x = rng.standard_normal(n + 2 * pad)
    k = np.exp(-0.5 * (np.arange(-pad, pad + 1) / max(corr, 1e-6)) ** 2)
    y = np.convolve(x, k / np.sqrt((k**2).sum()), mode="same")[pad : pad + n]
    return y


def procedural_window(
    frames: int, conf: TrajectoryConfig, fps: float, rng: np.random.Generator, motion: Motion | None = None
) -> TrajectoryWindow:
    """Smooth random drive: speed and curvature profiles integrated on a gently graded ground.

    Speed: mean and fluctuation within [speed_min, speed_max], correlation time ``speed_time``
    (:attr:`Motion.DRIVE`), or the piecewise-linear speed of a stop-and-go, a creep or a junction turn
    (:func:`motion_speed_knots`). Curvature: smooth noise up to ``curvature_max`` plus occasional sharp
    turns of ``turn_curvature`` (bump-shaped, so heading stays C¹); a junction turn has its own
    trapezoid curvature instead. Pitch follows the grade (random, or ``grade_profile``) and roll the
    banking (``bank_profile``); a small body vibration is added to pitch and roll, scaled to zero below
    1 m/s (a standing car's camera does not jitter, so standing poses are bit-identical).
    ``motion`` (default ``conf.motion``) :attr:`Motion.PAN_IN_PLACE` gives :func:`pan_in_place_window`.
    """
    motion = conf.motion if motion is None else Motion(motion)
    if motion is Motion.PAN_IN_PLACE:
        return pan_in_place_window(frames, conf, fps, rng)
    dt = 1.0 / fps
    sub = 10  # integrate finer than the frame rate
    n = (frames - 1) * sub + 1
    info: dict = {}
    if motion is Motion.DRIVE:
        lo, hi = conf.speed_min, conf.speed_max
        amp = 0.5 * (hi - lo)
        base = rng.uniform(lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo)) if hi > lo else lo
        v = np.clip(base + 0.5 * amp * _smooth_noise(rng, n, conf.speed_time * fps * sub), lo, hi)
    else:
        knot_t, knot_v, info = motion_speed_knots(motion, (frames - 1) * dt, conf, rng)
        v = np.interp(np.arange(n) * (dt / sub), knot_t, knot_v)  # exactly 0 between two zero knots
    ds = v * dt / sub
    s = np.concatenate([[0.0], np.cumsum(ds[:-1])])
    # curvature as a function of arc length, sampled on the time grid
    grid = np.arange(0.0, s[-1] + 2.0, 1.0)
    if motion is Motion.JUNCTION_TURN:
        k_t, n_turns = junction_curvature(s, info), 1
    else:
        kappa = conf.curvature_max * np.tanh(_smooth_noise(rng, len(grid), conf.curvature_length))
        n_turns = rng.poisson(conf.turn_rate * grid[-1])
        for _ in range(n_turns):
            c = rng.uniform(0, grid[-1])
            width = rng.uniform(8.0, 20.0)
            kappa += rng.choice([-1, 1]) * conf.turn_curvature * np.exp(-0.5 * ((grid - c) / width) ** 2)
        k_t = np.interp(s, grid, kappa)
    if conf.grade_profile:
        g_t = np.interp(s, *np.asarray(conf.grade_profile, dtype=np.float64).T)
    else:
        grade = conf.grade_max * np.tanh(_smooth_noise(rng, len(grid), conf.grade_length))
        g_t = np.interp(s, grid, grade)
    heading = np.concatenate([[0.0], np.cumsum(k_t[:-1] * ds[:-1])])
    fwd = np.stack([np.sin(heading), np.zeros_like(heading), np.cos(heading)], 1)
    pos = np.concatenate([np.zeros((1, 3)), np.cumsum(fwd[:-1] * ds[:-1, None], 0)])
    pos[:, 1] = -np.concatenate([[0.0], np.cumsum(g_t[:-1] * ds[:-1])])  # up is −y
    idx = np.arange(frames) * sub
    road_pitch = np.arctan(g_t[idx])  # nose up on a climb
    bank = (
        np.deg2rad(np.interp(s[idx], *np.asarray(conf.bank_profile, dtype=np.float64).T)) if conf.bank_profile else None
    )
    vib = np.deg2rad(conf.vibration_deg)
    moving = np.clip(v[idx] / 1.0, 0.0, 1.0)  # exactly 1 at 1 m/s and faster, 0 standing
    pitch = road_pitch + vib * _smooth_noise(rng, frames, 2.0) * moving
    roll = vib * _smooth_noise(rng, frames, 2.0) * moving
    if bank is not None:
        roll = roll + bank  # the body rolls with the road's cross-slope (+: right side lower)
    poses = np.empty((frames, 4, 4))
    for j, i in enumerate(idx):
        ry = rotvec_to_matrix(np.array([0.0, heading[i], 0.0]))
        # climbing tilts the forward axis towards −y: a positive rotation about x does that
        rx = rotvec_to_matrix(np.array([pitch[j], 0.0, 0.0]))
        rz = rotvec_to_matrix(np.array([0.0, 0.0, roll[j]]))
        poses[j] = make_pose(ry @ rx @ rz, pos[i])
    # with a road profile the world stays level (gravity +y), so the road's grade and banking are what
    # the profiles say: the first pose keeps the road's pitch and roll (mount_camera rebases what is written)
    profiled = bool(conf.grade_profile or conf.bank_profile)
    out = poses if profiled else rebase(poses)
    window = TrajectoryWindow(
        out,
        "procedural",
        {
            "mean_speed": float(path_lengths(out)[-1] / max((frames - 1) * dt, 1e-9)),
            "sharp_turns": int(n_turns),
            **({"motion": motion.value, **info} if motion is not Motion.DRIVE else {}),
        },
    )
    if profiled:
        # the road under each pose, exactly: the road frame's down axis (without the vibration) and bank
        window.road_normals = np.stack(
            [
                rotvec_to_matrix(np.array([0.0, heading[i], 0.0]))
                @ rotvec_to_matrix(np.array([road_pitch[j], 0.0, 0.0]))
                @ rotvec_to_matrix(np.array([0.0, 0.0, 0.0 if bank is None else bank[j]]))
                @ np.array([0.0, 1.0, 0.0])
                for j, i in enumerate(idx)
            ]
        )
        window.bank = np.zeros(frames) if bank is None else bank
    return window


def motion_speed_knots(
    motion: Motion, duration: float, conf: TrajectoryConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, dict]:
    """The speed of a stop-and-go, creep or junction turn as knots (times (K,), speeds (K,)) of a
    piecewise-linear profile covering ``duration`` s, and what ``scene.json`` records of it (``stands``:
    [[t_from, t_to], ...] the standing intervals; a junction turn's geometry).

    Stop-and-go and creep: a second of cruising, then cycles of braking (constant deceleration) to zero,
    standing ``stop_time``, pulling away (constant acceleration) to the next cruise speed and cruising
    ``cruise_time``. A junction turn stands ``stop_time`` from the start, pulls away to ``turn_speed``, turns
    (:func:`junction_curvature`) and accelerates to a ``stop_speed`` after it.
    """
    t, v = [0.0], []
    stands: list[list[float]] = []

    def go(dt_: float, v_to: float) -> None:
        t.append(t[-1] + dt_)
        v.append(v_to)

    if motion is Motion.JUNCTION_TURN:
        a = rng.uniform(*conf.pull_away_accel)
        v_turn = rng.uniform(*conf.turn_speed)
        radius, angle = rng.uniform(*conf.turn_radius), np.deg2rad(rng.uniform(*conf.turn_angle_deg))
        sign = float(rng.choice([-1.0, 1.0]))
        stand = rng.uniform(*conf.stop_time)
        v.append(0.0)
        go(stand, 0.0)
        stands.append([0.0, stand])
        go(v_turn / a, v_turn)
        approach = v_turn**2 / (2 * a) + rng.uniform(2.0, 4.0)  # the turn starts a few metres after rest
        ramp = min(3.0, angle * radius / 2)
        length = angle * radius + ramp  # the trapezoid: two ramps and a plateau at 1/radius
        go((approach + length - v_turn**2 / (2 * a)) / v_turn, v_turn)
        v_exit = rng.uniform(*conf.stop_speed)
        go(max(v_exit - v_turn, 0.0) / a, max(v_exit, v_turn))
        info = {"turn": {"start_m": approach, "length_m": length, "ramp_m": ramp, "radius_m": radius}}
        info["turn"].update({"angle_deg": float(np.rad2deg(angle)) * sign, "speed": v_turn})
    else:
        creep = motion is Motion.CREEP
        v.append(rng.uniform(*(conf.creep_speed if creep else conf.stop_speed)))
        go(rng.uniform(0.5, 1.5), v[-1])  # a second of cruising before the first brake
        info = {}
    while motion is not Motion.JUNCTION_TURN and t[-1] < duration:
        decel = rng.uniform(*(conf.creep_accel if creep else conf.stop_decel))
        go(v[-1] / decel, 0.0)
        stand = rng.uniform(*conf.stop_time)
        stands.append([t[-1], t[-1] + stand])
        go(stand, 0.0)
        accel = rng.uniform(*(conf.creep_accel if creep else conf.pull_away_accel))
        v_next = rng.uniform(*(conf.creep_speed if creep else conf.stop_speed))
        go(v_next / accel, v_next)
        go(rng.uniform(*conf.cruise_time), v_next)
    if t[-1] < duration:
        go(duration - t[-1] + 1.0, v[-1])
    return np.asarray(t), np.asarray(v), {"stands": [[float(a), float(b)] for a, b in stands], **info}


def junction_curvature(s: np.ndarray, info: dict) -> np.ndarray:
    """Curvature (1/m) at arc lengths ``s`` of a junction turn (``info["turn"]`` of
    :func:`motion_speed_knots`): a trapezoid, ramping linearly to ±1/radius over ``ramp_m`` (so heading is C¹),
    holding it and ramping back, integrating to the turn angle exactly."""
    turn = info["turn"]
    s0, length, ramp = turn["start_m"], turn["length_m"], turn["ramp_m"]
    k_max = np.sign(turn["angle_deg"]) / turn["radius_m"]
    shape = np.clip(np.minimum(np.minimum((s - s0) / ramp, 1.0), (s0 + length - s) / ramp), 0.0, 1.0)
    return k_max * shape


def pan_in_place_window(frames: int, conf: TrajectoryConfig, fps: float, rng: np.random.Generator) -> TrajectoryWindow:
    """A camera turning about its optical centre: sinusoidal yaw (peak rate ``pan_yaw_rate_deg`` per frame,
    period ``pan_period``) and pitch (amplitude ``pan_pitch_deg``, 1.7× the period), both zero at the first
    frame, and no translation at all (every centre exactly the origin)."""
    rate = np.deg2rad(rng.uniform(*conf.pan_yaw_rate_deg)) * fps  # rad/s at the peak
    period = rng.uniform(*conf.pan_period)
    pitch_amp = np.deg2rad(rng.uniform(*conf.pan_pitch_deg))
    t = np.arange(frames) / fps
    yaw = rate * period / (2 * np.pi) * np.sin(2 * np.pi * t / period)
    pitch = pitch_amp * np.sin(2 * np.pi * t / (1.7 * period))
    poses = np.stack(
        [
            make_pose(
                rotvec_to_matrix(np.array([0.0, y, 0.0])) @ rotvec_to_matrix(np.array([p, 0.0, 0.0])), np.zeros(3)
            )
            for y, p in zip(yaw, pitch)
        ]
    )
    info = {
        "motion": Motion.PAN_IN_PLACE.value,
        "mean_speed": 0.0,
        "yaw_rate_deg_per_frame": float(np.rad2deg(rate / fps)),
    }
    info.update({"pan_period_s": float(period), "pitch_amplitude_deg": float(np.rad2deg(pitch_amp))})
    return TrajectoryWindow(rebase(poses), "procedural", info)


def mount_camera(body: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera poses of a camera mounted at the body's origin with body-from-camera ``rotation`` (3, 3).

    ``body`` (F, 4, 4) are the trajectory's poses (the scene's world: gravity +y). Returns the
    camera poses in that world, ``body · [R 0; 0 1]`` (what is rendered), and the same rebased so
    that the first is the identity (what is written, as KITTI's ground truth starts). With the
    identity rotation both are ``body`` bit for bit.
    """
    M = np.eye(4)
    M[:3, :3] = rotation
    world = body @ M
    return world, rebase(world)


def make_trajectory(
    frames: int,
    split: Split,
    conf: TrajectoryConfig,
    fps: float,
    rng: np.random.Generator,
    library: dict[str, np.ndarray] | None,
    motion: Motion | None = None,
) -> TrajectoryWindow:
    """The trajectory of one sequence according to ``conf.source`` and ``motion`` (default
    ``conf.motion``): a TUM file's own motion for source tum, else a motion other than drive is
    procedural whatever the source."""
    if conf.source is TrajectorySource.TUM:
        return tum_window(conf.tum_file, frames, fps, conf.tum_start)
    motion = conf.motion if motion is None else Motion(motion)
    if motion is not Motion.DRIVE:
        return procedural_window(frames, conf, fps, rng, motion)
    source = conf.source
    if source is TrajectorySource.MIXED:
        source = TrajectorySource.KITTI if (library and rng.random() < 0.5) else TrajectorySource.PROCEDURAL
    if source is TrajectorySource.KITTI:
        if library is None:
            raise ConfigError("trajectory.source is kitti but no KITTI pose library was loaded")
        return kitti_window(library, frames, split, conf, fps, rng)
    return procedural_window(frames, conf, fps, rng, motion)
