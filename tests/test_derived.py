"""pairvo.pipelines.report.derived: the derived-night variants of real frames (dim and lit)."""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest

from pairvo.core.errors import InputError
from pairvo.core.trajectory_io import write_kitti
from pairvo.pipelines.readers import CameraIntrinsics, KittiReader, ResizedReader
from pairvo.pipelines.report.derived import NIGHT_VARIANTS, NightEffect, write_kitti_variant

K_SMALL = CameraIntrinsics(fx=160.0, fy=160.0, cx=160.0, cy=60.0, width=320, height=120)
LIT = NIGHT_VARIANTS["derived_night_lit"]


def _old_dim(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The derived night as it was before the lighting options (gain 0.22, gamma 1.6, 5 px blur, noise)."""
    x = (image.astype(np.float32) / 255.0) ** 1.6 * 255.0 * 0.22
    x = cv2.filter2D(x, -1, np.full((1, 5), 1.0 / 5, np.float32), borderType=cv2.BORDER_REFLECT)
    noise = rng.normal(0.0, 1.0, x.shape).astype(np.float32)
    x = x + noise * np.sqrt(2.0**2 + 0.9**2 * np.maximum(x, 0))
    return np.clip(np.rint(x - 3.0), 0, 255).astype(np.uint8)


def _forward_poses(n: int, step: float = 1.2) -> np.ndarray:
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 2, 3] = step * np.arange(n)
    return poses


def _tiny_kitti(root, n: int = 5, poses: bool = True):
    """A small KITTI-layout sequence: textured frames, a pinhole calib, forward motion."""
    rng = np.random.default_rng(7)
    (root / "image_0").mkdir(parents=True)
    for i in range(n):
        img = cv2.GaussianBlur(rng.integers(0, 256, (120, 320)).astype(np.uint8), (5, 5), 0)
        cv2.imwrite(str(root / "image_0" / f"{i:06d}.png"), img)
    P = np.zeros((3, 4))
    P[:, :3] = K_SMALL.K
    (root / "calib.txt").write_text("P0: " + " ".join(f"{v:.12e}" for v in P.ravel()) + "\n")
    if poses:
        write_kitti(root / "poses.txt", _forward_poses(n))
    return root


def test_the_default_is_the_old_dim_effect_bit_for_bit():
    img = np.random.default_rng(0).integers(0, 256, (90, 130)).astype(np.uint8)
    expected = _old_dim(img, np.random.default_rng(5))
    assert NIGHT_VARIANTS["derived_night_dim"] == NightEffect() and not NightEffect().lit
    assert np.array_equal(NightEffect().apply(img, np.random.default_rng(5)), expected)
    # what the lit variants need is ignored by the dim one
    got = NightEffect().apply(
        img, np.random.default_rng(5), K=K_SMALL, pose=np.eye(4), lamps=np.array([[0.0, -5.0, 20.0]])
    )
    assert np.array_equal(got, expected)


def test_the_lit_variant_writes_the_same_bytes_for_the_same_seed(tmp_path):
    src = _tiny_kitti(tmp_path / "src")
    a = write_kitti_variant(src, tmp_path / "a", scale=1.0, night=LIT, seed=3)
    b = write_kitti_variant(src, tmp_path / "b", scale=1.0, night=LIT, seed=3)
    c = write_kitti_variant(src, tmp_path / "c", scale=1.0, night=LIT, seed=4)
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert len(files) == 5 + 4  # frames, calib, times, poses, variant.json
    assert all((a / f).read_bytes() == (b / f).read_bytes() for f in files)
    assert (a / "image_0/000002.png").read_bytes() != (c / "image_0/000002.png").read_bytes()
    assert KittiReader(a).intrinsics == KittiReader(src).intrinsics


def test_a_folder_made_another_way_is_rebuilt_the_same_one_reused(tmp_path):
    src = _tiny_kitti(tmp_path / "src")
    out = write_kitti_variant(src, tmp_path / "v", scale=1.0, night=NightEffect(), seed=3)
    frame = out / "image_0" / "000002.png"
    stamp = frame.stat().st_mtime_ns
    assert write_kitti_variant(src, out, scale=1.0, night=NightEffect(), seed=3) == out
    assert frame.stat().st_mtime_ns == stamp  # same recipe: reused
    dim = frame.read_bytes()
    write_kitti_variant(src, out, scale=1.0, night=LIT, seed=3)  # another effect: rebuilt
    assert frame.read_bytes() != dim
    assert '"headlights": 2.6' in (out / "variant.json").read_text()


def test_street_lamps_need_the_ground_truth(tmp_path):
    src = _tiny_kitti(tmp_path / "src", poses=False)
    with pytest.raises(InputError, match="street lamps"):
        write_kitti_variant(src, tmp_path / "lit", scale=1.0, night=LIT)
    with pytest.raises(ValueError, match="pose"):
        LIT.apply(np.zeros((120, 320), np.uint8), np.random.default_rng(0), K=K_SMALL)
    write_kitti_variant(src, tmp_path / "dim", scale=1.0, night=NightEffect())  # the dim one does not


def test_the_headlight_cone_lights_the_road_ahead(shared_data):
    reader = ResizedReader(KittiReader(shared_data / "kitti" / "06-clip"), 0.5)
    K, poses = reader.intrinsics, reader.poses
    lamps = LIT.place_lamps(poses)
    img = reader.read_image(10)
    dim = NIGHT_VARIANTS["derived_night_dim"].apply(img, np.random.default_rng(0))
    lit = LIT.apply(img, np.random.default_rng(0), K=K, pose=poses[10], lamps=lamps)
    H, W = img.shape
    lower_centre = (slice(int(0.7 * H), H), slice(int(0.35 * W), int(0.65 * W)))
    assert lit[lower_centre].mean() > 2.0 * dim[lower_centre].mean()
    assert 8.0 < lit.mean() < 40.0  # still night
    # a cone: the road straight ahead gets more headlight than the road far to the side
    headlights_only = dataclasses.replace(NightEffect(), ambient=0.0, headlights=2.0)
    irr, _ = headlights_only.lighting(img.shape, K)
    assert irr[int(0.85 * H), W // 2] > 3.0 * irr[int(0.85 * H), 5]
    assert irr[int(0.85 * H), W // 2] > 3.0 * irr[0, W // 2]  # and little goes to the sky


def test_a_lamp_ahead_is_saturated_with_bloom():
    effect = dataclasses.replace(LIT, headlights=0.0, lamps=0.0)
    lamp = np.array([[2.0, -3.0, 25.0]])
    img = np.full((120, 320), 60, np.uint8)
    out = effect.apply(img, np.random.default_rng(0), K=K_SMALL, pose=np.eye(4), lamps=lamp)
    u, v = K_SMALL.cx + K_SMALL.fx * 2.0 / 25.0, K_SMALL.cy + K_SMALL.fy * -3.0 / 25.0
    assert out[round(v), round(u)] == 255
    assert (out == 255).sum() < 200
    ring = out[round(v), round(u) + 8]
    far = out[round(v), 20]
    assert ring > far + 10  # the bloom around it
    # nothing saturates with the lamp behind the camera
    behind = effect.apply(img, np.random.default_rng(0), K=K_SMALL, pose=np.eye(4), lamps=-lamp)
    assert (behind == 255).sum() == 0


def _saturated_centroid(img: np.ndarray) -> np.ndarray:
    vs, us = np.nonzero(img == 255)
    return np.array([us.mean(), vs.mean()])


def test_lamps_are_fixed_in_the_world():
    effect = dataclasses.replace(NightEffect(), ambient=0.3, lamp_heads=True, blur_px=1)
    world = np.array([[2.0, -4.0, 40.0]])
    img = np.full((120, 320), 60, np.uint8)
    for pose in (np.eye(4), _forward_poses(8, step=2.5)[7]):  # the camera 17.5 m further along
        pose = pose.copy()
        pose[0, 3] = 0.6  # and a little to the right
        out = effect.apply(img, np.random.default_rng(1), K=K_SMALL, pose=pose, lamps=world)
        cam = np.linalg.inv(pose) @ np.append(world[0], 1.0)
        expected = np.array([K_SMALL.cx + K_SMALL.fx * cam[0] / cam[2], K_SMALL.cy + K_SMALL.fy * cam[1] / cam[2]])
        assert np.allclose(_saturated_centroid(out), expected, atol=0.5)
        assert np.allclose(effect.project_lamps(K_SMALL, pose, world)[0, :2], expected)


def test_lamps_are_placed_along_the_trajectory(shared_data):
    poses = KittiReader(shared_data / "kitti" / "06-clip").poses
    lamps = LIT.place_lamps(poses)
    assert np.array_equal(lamps, LIT.place_lamps(poses))  # once per sequence, not per frame
    t = poses[:, :3, 3]
    path = np.sum(np.linalg.norm(np.diff(t, axis=0), axis=1))
    assert len(lamps) == int((path + LIT.lamp_lookahead - (LIT.lamp_phase - LIT.lamp_spacing)) // LIT.lamp_spacing) + 1
    sides = []
    for lamp in lamps:
        near = int(np.argmin(np.linalg.norm(t - lamp, axis=1)))
        cam = NightEffect.lamps_in_camera(poses[near], lamp[None])[0]
        if 0 < near < len(poses) - 1:  # beside the path, at the lamp's height above the road
            assert abs(abs(cam[0]) - LIT.lamp_offset) < 0.5 and abs(cam[2]) < 2.0
            assert abs(-cam[1] - (LIT.lamp_height - LIT.camera_height_m)) < 0.5
        sides.append(np.sign(cam[0]))
    assert all(a != b for a, b in zip(sides, sides[1:]))  # alternately left and right
    # the pool under a lamp beside the path: brighter at its foot than halfway to the next
    effect = dataclasses.replace(NightEffect(), ambient=0.0, lamps=1.0)
    K = ResizedReader(KittiReader(shared_data / "kitti" / "06-clip"), 0.5).intrinsics
    irr, _ = effect.lighting((K.height, K.width), K, poses[0], lamps)
    lamp = NightEffect.lamps_in_camera(poses[0], lamps)[2]  # 35 m ahead, on the right
    foot = np.array([lamp[0], LIT.camera_height_m, lamp[2]])  # below it on frame 0's road plane
    half = foot - np.array([0.0, 0.0, LIT.lamp_spacing / 2])
    (u, v), (uh, vh) = [(K.cx + K.fx * p[0] / p[2], K.cy + K.fy * p[1] / p[2]) for p in (foot, half)]
    assert 0 <= u < K.width and 0 <= v < K.height and 0 <= uh < K.width and 0 <= vh < K.height
    assert irr[round(v), round(u)] > 0.3 and irr[round(v), round(u)] > 3 * irr[round(vh), round(uh)]


def test_a_bonnet_covers_the_bottom_of_every_frame_alike_and_is_recorded(tmp_path):
    """The derived bonnet: the same static body in every frame (only its sensor noise changes), the
    road above it untouched, the recipe saying ``derived`` with the overlay, and a folder made
    without it rebuilt."""
    from pairvo.pipelines.report.derived import BonnetOverlay

    src = _tiny_kitti(tmp_path / "src")
    plain = write_kitti_variant(src, tmp_path / "v", scale=1.0)
    assert "bonnet" not in json.loads((plain / "variant.json").read_text())  # as folders made before bonnets
    bonnet = BonnetOverlay(noise=0.0)
    out = write_kitti_variant(src, tmp_path / "v", scale=1.0, bonnet=bonnet)
    frames = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted((out / "image_0").glob("*.png"))]
    source = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted((src / "image_0").glob("*.png"))]
    mask, _ = bonnet.layer(frames[0].shape, 0)
    assert mask.any() and not mask[: int(0.8 * mask.shape[0])].any()
    assert all(np.array_equal(f[mask], frames[0][mask]) for f in frames)  # static body
    assert all(np.array_equal(f[~mask], s[~mask]) for f, s in zip(frames, source))  # the scene untouched
    recipe = json.loads((out / "variant.json").read_text())
    assert recipe["data"] == "derived" and recipe["bonnet"] == dataclasses.asdict(bonnet)
