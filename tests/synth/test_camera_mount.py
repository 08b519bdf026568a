"""The per-sequence camera mount: drawn in range from the seed, the ground rendered at the drawn height,
recorded in scene.json and returned by the reader; and the roadside clutter close to the road."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from pairvo.core.errors import ConfigError
from pairvo.pipelines.readers import KittiReader, ResizedReader, open_sequence
from pairvo.pipelines.synth import CameraMount, load_depth, load_synth_preset
from pairvo.pipelines.synth.meshes import car_mesh
from pairvo.pipelines.synth.scene import Scene
from pairvo.pipelines.synth.trajectory import procedural_window
from pairvo.pipelines.synthesize import synthesize

#: a mount far from level, so that a sign error or a missing rotation cannot pass unnoticed
STRONG = {"height_m_range": [1.2, 2.0], "mount_pitch_deg_range": [2.0, 3.0], "mount_roll_deg_range": [-2.0, -1.0]}


@pytest.mark.parametrize("scenario", ["open_road", "park", "night"])
def test_presets_draw_mounts_in_range_and_deterministically(scenario):
    cam = load_synth_preset(scenario).camera
    assert cam.height_m_range == (1.2, 2.0)
    assert cam.mount_pitch_deg_range == (-3.0, 3.0) and cam.mount_roll_deg_range == (-2.0, 2.0)
    mounts = [cam.draw_mount(s) for s in range(300)]
    h = np.array([m.height_m for m in mounts])
    p = np.array([m.pitch_deg for m in mounts])
    r = np.array([m.roll_deg for m in mounts])
    assert 1.2 <= h.min() and h.max() <= 2.0 and h.max() - h.min() > 0.6
    assert -3.0 <= p.min() and p.max() <= 3.0 and p.max() - p.min() > 4.0
    assert -2.0 <= r.min() and r.max() <= 2.0 and r.max() - r.min() > 3.0
    assert abs(np.corrcoef(h, p)[0, 1]) < 0.2  # independent draws
    assert [cam.draw_mount(s) for s in range(300)] == mounts  # same seed, same mount
    assert load_synth_preset(scenario).camera.draw_mount(7) == mounts[7]


def test_fixed_mounts():
    cam = load_synth_preset("open_road").camera
    legacy = dataclasses.replace(
        cam, height_m=1.73, height_m_range=(), mount_pitch_deg_range=(0.0, 0.0), mount_roll_deg_range=(0.0, 0.0)
    )
    assert legacy.draw_mount(3) == CameraMount(1.73, 0.0, 0.0)
    np.testing.assert_array_equal(legacy.draw_mount(3).rotation, np.eye(3))
    pinned = load_synth_preset(
        "open_road",
        overrides={
            "camera": {
                "height_m_range": [1.4, 1.4],
                "mount_pitch_deg_range": [1, 1],
                "mount_roll_deg_range": [-0.5, -0.5],
            }
        },
    ).camera
    assert pinned.draw_mount(3) == pinned.draw_mount(99) == CameraMount(1.4, 1.0, -0.5)


def test_mount_rotation_signs():
    up = CameraMount(1.5, 3.0, 0.0).rotation
    assert up[1, 2] < 0 and np.isclose(np.degrees(np.arcsin(-up[1, 2])), 3.0)  # the optical axis points up (−y)
    rolled = CameraMount(1.5, 0.0, 2.0).rotation
    assert rolled[1, 0] > 0 and np.isclose(np.degrees(np.arcsin(rolled[1, 0])), 2.0)  # x axis dips (+y)
    R = CameraMount(1.5, -2.5, 1.5).rotation
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)


@pytest.mark.parametrize(
    "camera,match",
    [
        ({"height_m_range": [2.0, 1.2]}, "height_m_range"),
        ({"height_m_range": [-1.0, 1.0]}, "height_m_range"),
        ({"height_m_range": [1.5]}, "height_m_range"),
        ({"mount_pitch_deg_range": [-60.0, 3.0]}, "mount_pitch_deg_range"),
        ({"mount_roll_deg_range": [2.0, -2.0]}, "mount_roll_deg_range"),
    ],
)
def test_bad_mount_ranges_are_refused(camera, match):
    with pytest.raises(ConfigError, match=match):
        load_synth_preset("open_road", overrides={"camera": camera})


@pytest.fixture(scope="module")
def mounted_sequence(tmp_path_factory):
    """A short open-road sequence on a flat, vibration-free road, with a strong mount and no traffic."""
    conf = load_synth_preset(
        "open_road",
        overrides={"camera": STRONG, "trajectory": {"source": "procedural", "grade_max": 0.0, "vibration_deg": 0.0}},
    )
    return conf, synthesize(
        conf, tmp_path_factory.mktemp("mount"), "train", 1, 3, seed=4, moving=False, progress=False
    ) / "00"


def _road_pixels(seq, i):
    """(u, v, depth) of the road straight ahead: the bottom rows of the central columns."""
    depth = load_depth(seq, i)
    H, W = depth.shape
    v, u = np.mgrid[H - 40 : H, W // 2 - 60 : W // 2 + 60]
    z = depth[v, u]
    ok = z > 0
    return u[ok].astype(float), v[ok].astype(float), z[ok].astype(float)


def _plane_depth(K, R_cw, centre, normal, offset, u, v):
    """Depth z along camera rays (u, v) to the plane normal·X = offset (world), camera rotation R_cw, centre."""
    rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u)], 1) @ R_cw.T
    return (offset - normal @ centre) / (rays @ normal)


def test_rendered_ground_lies_at_the_drawn_height(mounted_sequence):
    conf, seq = mounted_sequence
    meta = json.loads((seq / "scene.json").read_text())
    m = meta["camera_mount"]
    assert 1.2 <= m["height_m"] <= 2.0 and 2.0 <= m["pitch_deg"] <= 3.0 and -2.0 <= m["roll_deg"] <= -1.0
    mount = CameraMount(m["height_m"], m["pitch_deg"], m["roll_deg"])
    assert conf.camera.draw_mount(meta["scene_seed"]) == mount
    r = KittiReader(seq)
    K = r.intrinsics
    np.testing.assert_allclose(r.poses[0], np.eye(4), atol=1e-12)  # written poses start at the identity
    # the written world is the first camera's: gravity (body down) is the mount's rotated y axis
    down = mount.rotation[1]
    for i in range(len(r)):
        u, v, z = _road_pixels(seq, i)
        assert len(z) > 3000
        R, C = r.poses[i][:3, :3], r.poses[i][:3, 3]
        plane = _plane_depth(K, R, C, down, down @ C + m["height_m"], u, v)
        rel = np.abs(z / plane - 1)
        assert np.median(rel) < 0.002 and np.percentile(rel, 95) < 0.006, (i, np.median(rel))
        # the height the road pixels give back, through the drawn pitch and roll
        X = np.stack([(u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z], 1)
        assert np.median(X @ mount.rotation[1]) == pytest.approx(m["height_m"], abs=0.01)
    # and the same pixels are far from a level camera at the drawn height, or a 1.65 m one
    u, v, z = _road_pixels(seq, 0)
    for wrong in (CameraMount(m["height_m"]), CameraMount(1.65, m["pitch_deg"], m["roll_deg"])):
        plane = _plane_depth(K, np.eye(3), np.zeros(3), wrong.rotation[1], wrong.height_m, u, v)
        assert np.median(np.abs(z / plane - 1)) > 0.03


def test_scene_json_and_reader_record_the_mount(mounted_sequence):
    _, seq = mounted_sequence
    meta = json.loads((seq / "scene.json").read_text())
    assert set(meta["camera_mount"]) == {"height_m", "pitch_deg", "roll_deg"}
    assert meta["camera"]["height_m"] == meta["camera_mount"]["height_m"]
    reader = open_sequence(f"synthetic:{seq}")
    assert reader.camera_height_m == meta["camera_mount"]["height_m"]
    assert ResizedReader(reader, 0.5).camera_height_m == meta["camera_mount"]["height_m"]
    assert KittiReader(seq).camera_height_m is None


def test_same_seed_same_mount_different_seeds_differ(tmp_path):
    conf = load_synth_preset("park", overrides={"trajectory": {"source": "procedural"}})
    a = synthesize(conf, tmp_path / "a", "train", 3, 2, seed=1, moving=False, progress=False)
    b = synthesize(conf, tmp_path / "b", "train", 1, 2, seed=1, moving=False, progress=False)
    mounts = [json.loads((a / f"{k:02d}" / "scene.json").read_text())["camera_mount"] for k in range(3)]
    assert json.loads((b / "00" / "scene.json").read_text())["camera_mount"] == mounts[0]
    assert len({m["height_m"] for m in mounts}) == 3
    assert (a / "00" / "poses.txt").read_bytes() == (b / "00" / "poses.txt").read_bytes()


# ---------- roadside clutter


def _roadside(scenario, chunks=range(0, 6), **scene):
    conf = load_synth_preset(scenario, overrides={"trajectory": {"source": "procedural"}, "scene": scene})
    w = procedural_window(150, conf.trajectory, 10.0, np.random.default_rng(2))
    sc = Scene(w.poses, conf.scene, 1.65, 9, 10.0)
    parts = []
    for c in chunks:
        p, _, _ = sc.path.frame_at(np.array([(c + 0.5) * conf.scene.chunk_length]))
        edge = sc.roadside.road_edge(c, p[0].copy(), np.random.default_rng(0))
        parts += [m[:, 0:3].astype(np.float64) + p[0] for m in edge]
    return conf, sc, parts


def test_open_road_lines_the_road_with_parked_cars_kerbs_walls_and_hedges():
    conf, sc, parts = _roadside("open_road")
    prof = sc.profile
    assert len(parts) > 30
    heights, lateral = [], []
    for pts in parts:
        _, d, y = sc.path.sd(pts[:, [0, 2]])
        # never over a driven lane (the ego lane and everything left of it)
        assert ((d >= prof.lane_width / 2 - 0.02) | (d <= prof.road_lo + 0.02)).all()
        heights.append(float((y - pts[:, 1]).max()))
        lateral.append(float(np.where(d > 0, d - prof.road_hi, prof.road_lo - d).min()))  # beyond the road edge
    heights, lateral = np.array(heights), np.array(lateral)
    kerbs = np.isclose(heights, conf.scene.kerb_height, atol=0.01)
    cars = np.array([len(pts) == len(car_mesh()) for pts in parts])
    assert kerbs.sum() == 2 * 6  # one run per side per chunk
    assert cars.sum() >= 5 and (lateral[cars] < 0.6).all()  # at the road edge
    close = ~kerbs & ~cars
    assert close.sum() >= 5 and (lateral[close] < prof.shoulder + 3.0).all()  # within a few metres of it
    # deterministic: the same chunk twice gives the same bytes
    _, _, again = _roadside("open_road")
    assert all(np.array_equal(a, b) for a, b in zip(parts, again)) and len(again) == len(parts)


def test_roadside_densities_come_from_the_config():
    _, _, none = _roadside(
        "open_road", parked_cars_per_100m=0.0, kerb_height=0.0, low_walls_per_100m=0.0, hedges_per_100m=0.0
    )
    assert none == []
    _, _, few = _roadside(
        "open_road", parked_cars_per_100m=1.0, kerb_height=0.0, low_walls_per_100m=0.0, hedges_per_100m=0.0
    )
    _, _, many = _roadside(
        "open_road", parked_cars_per_100m=8.0, kerb_height=0.0, low_walls_per_100m=0.0, hedges_per_100m=0.0
    )
    assert len(many) > 3 * max(len(few), 1)


def test_parked_cars_keep_off_pedestrian_walks():
    conf, sc, parts = _roadside("night", pedestrians_per_km=50.0, parked_car_offset=[1.0, 1.3], kerb_height=0.0)
    walks = [sc.profile.road_hi + sc.profile.shoulder / 2, sc.profile.road_lo - sc.profile.shoulder / 2]
    for pts in parts:
        _, d, _ = sc.path.sd(pts[:, [0, 2]])
        for w in walks:
            assert not ((d.min() < w) & (w < d.max()))
