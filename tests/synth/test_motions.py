"""The renderer's motions (stop-and-go, creep, junction turn, pan in place) and road profiles (vertical
curves, banking), checked on the trajectory and scene functions themselves; one tiny render."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pairvo.core.errors import ConfigError, InputError
from pairvo.pipelines.synth import load_synth_preset
from pairvo.pipelines.synth.config import CameraMount, Motion, SceneConfig, Split, TrajectoryConfig, TrajectorySource
from pairvo.pipelines.synth.road import ScenePath
from pairvo.pipelines.synth.scene import Scene
from pairvo.pipelines.synth.traffic import moving_poses
from pairvo.pipelines.synth.trajectory import make_trajectory, mount_camera, procedural_window, tum_window
from pairvo.pipelines.synthesize import synthesize

FPS = 10.0


def _window(motion, frames=160, seed=0, **conf):
    return procedural_window(
        frames, TrajectoryConfig(source="procedural", motion=motion, **conf), FPS, np.random.default_rng(seed)
    )


def _speeds(poses):
    """Speed (F−1,) m/s between consecutive frames."""
    return np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1) * FPS


def _standing_pairs(w):
    """Indices j whose pair (j, j+1) lies wholly inside a standing interval."""
    t = np.arange(len(w.poses)) / FPS
    return [j for j in range(len(t) - 1) if any(a <= t[j] and t[j + 1] <= b for a, b in w.info["stands"])]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stop_and_go_stands_bit_identical_then_pulls_away(seed):
    w = _window(Motion.STOP_AND_GO, seed=seed)
    pairs = _standing_pairs(w)
    assert len(pairs) >= 15  # stop_time is at least 2 s
    for j in pairs:  # position and rotation: no creep, no vibration while standing
        assert np.array_equal(w.poses[j], w.poses[j + 1])
    v = _speeds(w.poses)
    t_end = w.info["stands"][0][1]
    after = np.arange(len(v)) / FPS >= t_end + 0.1
    a = np.diff(v[after][:8]) * FPS  # the first 0.8 s of the pull-away
    assert 1.0 - 1e-6 <= a.min() and a.max() <= 2.5 + 1e-6
    # the speed recovers: within stop_speed once pull_away_accel had time to reach it
    assert v[after].max() >= 6.0 - 1e-6 or len(v[after]) < 60


def test_creep_keeps_to_creep_speed_with_stops():
    w = _window(Motion.CREEP, frames=300)
    v = _speeds(w.poses)
    assert v.max() <= 2.0 + 1e-6 and len(w.info["stands"]) >= 2
    for j in _standing_pairs(w):
        assert np.array_equal(w.poses[j], w.poses[j + 1])


def test_junction_turn_from_standstill_has_the_drawn_radius_and_angle():
    w = _window(Motion.JUNCTION_TURN, frames=160, seed=4)
    turn = w.info["turn"]
    assert w.info["stands"][0][0] == 0.0
    assert np.array_equal(w.poses[0], w.poses[1])  # stands at the start
    fwd = w.poses[:, :3, 2]
    heading = np.unwrap(np.arctan2(fwd[:, 0], fwd[:, 2]))
    assert np.rad2deg(heading[-1] - heading[0]) == pytest.approx(turn["angle_deg"], abs=0.5)
    assert 80.0 <= abs(turn["angle_deg"]) <= 95.0 and 6.0 <= turn["radius_m"] <= 10.0
    # curvature on the plateau: heading change per metre of (horizontal) path
    xz = w.poses[:, :3, 3][:, [0, 2]]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xz, axis=0), axis=1))])
    plateau = (s > turn["start_m"] + turn["ramp_m"] + 0.5) & (
        s < turn["start_m"] + turn["length_m"] - turn["ramp_m"] - 0.5
    )
    kappa = (np.diff(heading) / np.maximum(np.diff(s), 1e-12))[plateau[1:] & plateau[:-1]]
    assert plateau.sum() >= 5
    assert np.abs(kappa).mean() == pytest.approx(1.0 / turn["radius_m"], rel=0.03)
    v = np.linalg.norm(np.diff(xz, axis=0), axis=1)[plateau[1:] & plateau[:-1]] * FPS  # horizontal, as driven
    assert v == pytest.approx(turn["speed"], rel=1e-3)
    assert 2.0 <= turn["speed"] <= 5.0


def test_pan_in_place_turns_about_a_fixed_optical_centre():
    w = _window(Motion.PAN_IN_PLACE, frames=120)
    assert np.abs(w.poses[:, :3, 3]).max() <= 1e-9
    # with a mount pitch and roll too: the camera's centre stays where it was

    _, cam = mount_camera(w.poses, CameraMount(1.5, 2.0, -1.0).rotation)
    assert np.abs(cam[:, :3, 3]).max() <= 1e-9
    fwd = w.poses[:, :3, 2]
    yaw = np.rad2deg(np.arctan2(fwd[:, 0], fwd[:, 2]))
    rate = np.abs(np.diff(yaw))
    assert 0.45 <= rate.max() <= 2.05 and rate.max() == pytest.approx(w.info["yaw_rate_deg_per_frame"], rel=0.02)
    pitch = np.rad2deg(np.arcsin(-fwd[:, 1]))
    assert np.abs(pitch).max() >= 0.5


CREST = ((0.0, 0.04), (30.0, 0.04), (110.0, -0.04))


def test_crest_grade_profile_and_camera_height_above_the_road():
    w = _window(
        Motion.DRIVE,
        frames=150,
        speed_min=8.0,
        speed_max=8.0,
        curvature_max=0.002,
        turn_rate=0.0,
        vibration_deg=0.0,
        grade_profile=CREST,
    )
    height = 1.65
    path = ScenePath(w.poses, height, w.road_normals, w.bank)
    inside = (path.s > 2) & (path.s < path.length - 2)
    grade = -np.gradient(path.p[:, 1], path.s)[inside]  # up is −y
    want = np.interp(path.s[inside], [p[0] for p in CREST], [p[1] for p in CREST])
    assert np.abs(grade - want).max() < 2e-3  # the road's grade, per metre, is the profile's
    assert grade.max() > 0.035 and grade.min() < -0.035
    # the camera stands mount height above the road along the road's normal: the road surface at the foot
    centres = w.poses[:, :3, 3]
    foot = centres + height * w.road_normals
    # (to 0.5 mm: the road is sampled every metre along a vertical curve)
    assert np.abs(path.ground_height(foot[:, [0, 2]]) - foot[:, 1]).max() < 5e-4
    # and the normal is perpendicular to the road (its tangent along the camera's motion)
    tangent = np.diff(foot, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    assert np.abs((tangent * w.road_normals[:-1]).sum(1)).max() < 2e-3
    # the body pitches with the road: the forward axis climbs at the grade
    fwd = w.poses[:, :3, 2]
    assert (
        np.abs(
            -fwd[:, 1] / np.hypot(fwd[:, 0], fwd[:, 2]) - np.interp(np.arange(150) * 0.8, *np.asarray(CREST).T)
        ).max()
        < 2e-3
    )


def test_banked_road_tilts_across_and_the_body_rolls_with_it():
    bank = ((0.0, 0.0), (20.0, 3.0), (60.0, 3.0), (100.0, -3.0))
    w = _window(
        Motion.DRIVE,
        frames=120,
        speed_min=8.0,
        speed_max=8.0,
        vibration_deg=0.0,
        bank_profile=bank,
        curvature_max=1e-6,
        turn_rate=0.0,
    )
    path = ScenePath(w.poses, 1.5, w.road_normals, w.bank)
    for s_probe, deg in ((40.0, 3.0), (10.0, 1.5)):
        p, _, r = path.frame_at(np.array([s_probe]))
        pts = p + np.array([[-2.0], [2.0]]) * r
        y = path.ground_height(pts[:, [0, 2]])
        assert (y[1] - y[0]) / 4.0 == pytest.approx(np.tan(np.deg2rad(deg)), abs=1e-3)  # +: right side lower
    # the camera's x axis dips to the right by the bank (5 s in: 40 m, bank 3 deg)
    x_axis = w.poses[50, :3, 0]
    assert np.rad2deg(np.arcsin(x_axis[1])) == pytest.approx(3.0, abs=0.05)
    foot = w.poses[:, :3, 3] + 1.5 * w.road_normals
    # (to 0.5 mm: the road is sampled every metre along a vertical curve)
    assert np.abs(path.ground_height(foot[:, [0, 2]]) - foot[:, 1]).max() < 5e-4


def test_cars_cross_ahead_while_the_ego_car_stands():
    w = _window(Motion.STOP_AND_GO, frames=160, seed=1)
    conf = SceneConfig(crossing_cars_per_stop=4.0)
    scene = Scene(w.poses, conf, 1.65, 7, FPS, stands=w.info["stands"])
    crossing = [o for o in scene.moving if o.crossing]
    assert crossing
    t0, t1 = w.info["stands"][0]
    stand_pos = w.poses[int(np.ceil(t0 * FPS)), :3, 3]
    for o in crossing:
        t_pass = -o.d / o.speed
        assert t0 <= t_pass <= t1
        objs, T = moving_poses([o], scene.path, t_pass)
        ahead = np.linalg.norm((T[0, :3, 3] - stand_pos)[[0, 2]])
        assert ahead == pytest.approx(conf.crossing_distance, abs=2.5)
        # it moves across the path, not along it
        _, tan, _ = scene.path.frame_at(np.array([o.s0]))
        assert abs(T[0, :3, 2] @ tan[0]) < 0.05


def test_motion_mix_draw_is_deterministic_and_per_sequence():
    conf = TrajectoryConfig(source="mixed", motion_mix=(("drive", 1.0), ("stop_and_go", 1.0), ("creep", 1.0)))
    draws = [conf.draw_motion(seed) for seed in range(60)]
    assert draws == [conf.draw_motion(seed) for seed in range(60)]
    assert set(draws) == {Motion.DRIVE, Motion.STOP_AND_GO, Motion.CREEP}


def _write_tum(path, stamps, positions, yaws):
    """A TUM ground truth: the camera at ``positions`` (N, 3), turned by ``yaws`` (rad) about its y axis."""
    rows = [
        f"{t:.4f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} 0 {np.sin(a / 2):.9f} 0 {np.cos(a / 2):.9f}"
        for t, p, a in zip(stamps, positions, yaws)
    ]
    path.write_text("# timestamp tx ty tz qx qy qz qw\n" + "\n".join(rows) + "\n")
    return path


def test_a_tum_source_plays_the_recorded_motion_at_the_camera_rate(tmp_path):
    """Real handheld motion: the file's poses at start + j / fps, rebased; a window past its end is refused."""
    t = 1305031102.0 + 0.01 * np.arange(301)  # 3 s at 100 Hz, as TUM's motion capture
    s = t - t[0]
    f = _write_tum(tmp_path / "gt.txt", t, np.stack([0.1 * s, 0.02 * s, 0.3 * s], 1) + [1.0, 2.0, 3.0], 0.2 * s)
    w = tum_window(f, 31, 30.0, start=1.0)
    assert w.info["motion"] == "handheld" and w.source.startswith("tum:gt.txt 1.00..2.00")
    np.testing.assert_array_equal(w.poses[0], np.eye(4))
    # from 1 s to 2 s: the camera turned 0.2 rad about y and moved (0.1, 0.02, 0.3) m in the first camera's axes
    R0 = np.array([[np.cos(0.2), 0, np.sin(0.2)], [0, 1, 0], [-np.sin(0.2), 0, np.cos(0.2)]])
    np.testing.assert_allclose(w.poses[-1, :3, 3], R0.T @ [0.1, 0.02, 0.3], atol=1e-6)
    np.testing.assert_allclose(
        np.degrees(np.arccos((np.trace(w.poses[-1, :3, :3]) - 1) / 2)), np.degrees(0.2), atol=1e-4
    )
    assert w.info["mean_speed"] == pytest.approx(np.linalg.norm([0.1, 0.02, 0.3]), rel=1e-4)
    conf = TrajectoryConfig(source=TrajectorySource.TUM, tum_file=str(f), tum_start=1.0)
    played = make_trajectory(31, Split.TEST, conf, 30.0, np.random.default_rng(0), None)
    np.testing.assert_array_equal(played.poses, w.poses)
    with pytest.raises(InputError, match=r"missing.txt"):  # before anything is rendered
        synthesize(
            load_synth_preset(
                "park", overrides={"trajectory": {"source": "tum", "tum_file": str(tmp_path / "missing.txt")}}
            ),
            tmp_path / "out",
            "test",
            1,
            5,
        )
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*.png"))
    too_long = r"gt.txt: its poses cover 3.0 s; 62 frames at 30 frames/s from 1 s need 3.0 s"
    with pytest.raises(ConfigError, match=too_long):
        tum_window(f, 62, 30.0, start=1.0)


def test_drive_configs_keep_their_fingerprint_keys():
    """The new keys are left out of scene.json's config (and the fingerprint) while they are off."""
    plain = load_synth_preset("park").to_dict()
    assert "motion" not in plain["trajectory"] and "grade_profile" not in plain["trajectory"]
    assert "crossing_cars_per_stop" not in plain["scene"] and "asphalt_albedo" not in plain["scene"]
    assert "tum_file" not in plain["trajectory"] and "tum_start" not in plain["trajectory"]
    on = load_synth_preset("park", overrides={"trajectory": {"motion": "creep"}}).to_dict()
    assert on["trajectory"]["motion"] == "creep" and on["trajectory"]["creep_speed"] == [0.2, 2.0]


@pytest.mark.parametrize(
    "section, values, key",
    [
        ("trajectory", {"motion_mix": [["stopp", 1.0]]}, "trajectory.motion_mix"),
        ("trajectory", {"motion": "creep", "source": "kitti"}, "trajectory.motion"),
        ("trajectory", {"motion": "creep", "source": "tum"}, "trajectory.motion"),
        ("trajectory", {"stop_time": [3.0, 1.0]}, "trajectory.stop_time"),
        ("trajectory", {"pull_away_accel": [0.0, 2.0]}, "trajectory.pull_away_accel"),
        ("trajectory", {"grade_profile": [[0, 0.0], [0, 0.05]]}, "trajectory.grade_profile"),
        ("trajectory", {"bank_profile": [[0, 20.0]]}, "trajectory.bank_profile"),
        ("scene", {"crossing_cars_per_stop": -1.0}, "scene.crossing_cars_per_stop"),
        ("scene", {"asphalt_albedo": 1.5}, "scene.asphalt_albedo"),
    ],
)
def test_bad_motion_and_road_keys_name_the_key(section, values, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_synth_preset("park", overrides={section: values})


@pytest.mark.slow  # renders
def test_rendered_standstill_writes_identical_poses_and_depth(tmp_path):
    """A junction turn stands for its first 2 s: the written poses and rendered depth are identical."""
    conf = load_synth_preset(
        "park",
        overrides={
            "trajectory": {"source": "procedural", "motion": "junction_turn"},
            "camera": {"downscale": 8.0},
        },
    )
    seq = synthesize(conf, tmp_path, "test", 1, 4, moving=False, progress=False) / "00"
    poses = np.loadtxt(seq / "poses.txt")
    assert (poses == poses[0]).all()
    depth = [(seq / "depth" / f"{i:06d}.png").read_bytes() for i in range(4)]
    assert len(set(depth)) == 1
    meta = json.loads((seq / "scene.json").read_text())
    assert meta["trajectory"]["motion"] == "junction_turn" and meta["trajectory"]["stands"][0][0] == 0.0
