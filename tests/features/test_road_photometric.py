"""The photometric road sweep: a textured road rendered in two views with a known pose."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pairvo.features.road_photometric import (
    PHOTO_SIGMA,
    REMAP_ROW,
    _remap_points,
    photometric_curvature,
    photometric_road,
    photometric_step,
)
from pairvo.features.road_plane import RoadPlaneConfig

W, H, F = 620, 188, 360.0
K = np.array([[F, 0, W / 2], [0, F, 60.0], [0, 0, 1]])  # KITTI half size; principal point high: most rows see the road


def _texture(seed: int = 0) -> np.ndarray:
    """A road texture over X ∈ [−8, 8], Z ∈ [0, 48] (steps) in 5 cm cells, smoothed over two: grain
    that the far bin (≈ 20 steps ahead, 0.5 px per cell) still resolves without aliasing."""
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.uniform(0, 255, (960, 320)).astype(np.float32), (0, 0), 2.0)


def _render(tex: np.ndarray, centre: np.ndarray, R_wc: np.ndarray, height: float, gain: float = 1.0) -> np.ndarray:
    """The road plane y = ``height`` (world = camera-0 axes, y down) seen by a camera at ``centre``
    (3,) with camera-to-world rotation ``R_wc``; the sky (rays that miss) a flat gray. Rendered at
    4× and averaged down, as a sensor integrates over its pixels (no aliasing of far texture)."""
    ss = 4
    v, u = np.mgrid[0 : H * ss, 0 : W * ss].astype(np.float64)
    u, v = (u + 0.5) / ss - 0.5, (v + 0.5) / ss - 0.5
    rays = np.stack([(u - K[0, 2]) / F, (v - K[1, 2]) / F, np.ones_like(u)], -1) @ R_wc.T
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (height - centre[1]) / rays[..., 1]
        X, Z = centre[0] + lam * rays[..., 0], centre[2] + lam * rays[..., 2]
    hit = (lam > 0) & np.isfinite(lam)
    mx = np.where(hit, (X + 8.0) / 0.05, -1).astype(np.float32)
    mz = np.where(hit, Z / 0.05, -1).astype(np.float32)
    img = cv2.remap(tex, mx, mz, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=128.0)
    img = cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA)
    return np.clip(gain * img, 0, 255).astype(np.uint8)


def _pair(height: float = 1.65, yaw_deg: float = 0.0):
    """Two frames one step apart (forward, with a yaw), the pose ``X1 = R·X0 + t`` and the true step
    in camera heights (1 / height)."""
    tex = _texture()
    c = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    R_wc1 = np.array([[c[0], 0, c[1]], [0, 1, 0], [-c[1], 0, c[0]]])  # camera 1 to camera-0 axes
    C1 = np.array([0.0, 0.0, 1.0])
    img0 = _render(tex, np.zeros(3), np.eye(3), height)
    img1 = _render(tex, C1, R_wc1, height, gain=1.3)  # exposure changed: ZNCC does not mind
    R = R_wc1.T
    return img0, img1, R, -R @ C1, 1.0 / height


@pytest.mark.parametrize("yaw_deg", [0.0, 2.0])
def test_the_sweep_finds_the_step_of_a_textured_road(yaw_deg):
    img0, img1, R, t, truth = _pair(yaw_deg=yaw_deg)
    conf = RoadPlaneConfig()
    for centre in (truth * 1.15, None):  # around a sparse estimate, and the coarse sweep without one
        road = photometric_road(img0, img1, K, R, t, np.array([0.0, 1.0, 0.0]), centre, conf)
        assert road is not None
        ok = np.isfinite(road.step)
        assert ok.sum() >= 2
        assert np.all(np.abs(road.step[ok] / truth - 1) < 0.01), road.step / truth
        assert np.all(np.diff(road.dist[ok]) > 0) and np.all(road.sigma[ok] > 0)
        step, sigma = photometric_step(road.step[None], road.dist[None], road.sigma[None], np.zeros(1))
        assert abs(step[0] / truth - 1) < 0.01 and sigma[0] >= PHOTO_SIGMA


def test_a_road_the_patch_cannot_see_gives_nothing():
    img0, img1, R, t, _ = _pair()
    conf = RoadPlaneConfig(photo_near=60.0, photo_far=80.0)  # beyond the horizon of this camera
    assert photometric_road(img0, img1, K, R, t, np.array([0.0, 1.0, 0.0]), 0.6, conf) is None


def test_the_curvature_correction_undoes_a_sag():
    """A sag k = κ·h reads each bin's planar step 1 / (1 − k·a²/2) long; the bins' own curvature
    recovers k and the corrected step is the road's under the camera."""
    k, inv_d = 0.004, 0.6
    dist = np.array([[3.8, 6.2, 10.0]])
    step = inv_d / (1 - 0.5 * k * dist**2)
    measured = photometric_curvature(step, dist, 0.02)
    assert measured[0] == pytest.approx(k, rel=0.2)  # first order in k·a²
    exact, _ = photometric_step(step, dist, np.full((1, 3), 0.01), np.array([k]))
    assert exact[0] == pytest.approx(inv_d, rel=1e-9)
    flat, _ = photometric_step(step, dist, np.full((1, 3), 0.01), np.zeros(1))
    assert flat[0] > 1.05 * inv_d  # uncorrected, the sag reads long
    none = photometric_curvature(np.array([[0.6, np.nan, np.nan]]), dist, 0.02)
    assert np.isnan(none[0])


def test_the_photometric_fields_are_checked():
    from pairvo.core.errors import ConfigError

    with pytest.raises(ConfigError, match="photo_near"):
        RoadPlaneConfig(photo_near=20.0, photo_far=10.0)
    with pytest.raises(ConfigError, match="photo_samples"):
        RoadPlaneConfig(photo_samples=3)


def test_the_feature_stage_writes_the_sweep_and_it_reads_the_step(tiny_features):
    """Extracted rendered park pairs carry the sweep's columns (the stage keeps each frame's image
    for it), and their step × the true camera height is the true step (a break anywhere fails)."""
    from pairvo.features.pair_tables import open_table
    from pairvo.features.road_photometric import N_BINS, PHOTO_COLUMNS

    pairs = open_table(tiny_features, "pairs").to_table().to_pydict()
    assert set(PHOTO_COLUMNS) <= set(pairs)
    rows = [i for i, s in enumerate(pairs["status"]) if s == "ok"]
    col = lambda what: np.array(  # noqa: E731
        [
            [
                np.nan if pairs[f"road_photo_{what}{b}"][i] is None else pairs[f"road_photo_{what}{b}"][i]
                for b in range(N_BINS)
            ]
            for i in rows
        ],
        float,
    )
    step, _ = photometric_step(col("step"), col("dist"), col("sigma"), np.zeros(len(rows)))
    measured = np.isfinite(step)
    assert measured.sum() >= 0.8 * len(rows) > 0
    true = np.array([np.linalg.norm([pairs[f"gt_t{a}"][i] for a in "xyz"]) for i in rows])
    height = np.array([pairs["camera_height"][i] for i in rows])
    ratio = height[measured] * step[measured] / true[measured]
    assert abs(np.median(ratio) - 1) < 0.05, ratio


def test_remapped_points_past_a_map_row_and_outside_the_image():
    """Positions laid out over several map rows sample bilinearly; those outside read −1."""
    img = (np.arange(40 * 30, dtype=np.float32).reshape(40, 30) % 97) + 1.0
    rng = np.random.default_rng(3)
    n = REMAP_ROW + 37
    x = rng.uniform(-5, 34, n).astype(np.float32)
    y = rng.uniform(-5, 44, n).astype(np.float32)
    got = _remap_points(img, x, y)
    assert got.shape == (n,)
    inside = (x >= 0) & (x <= 29) & (y >= 0) & (y <= 39)
    x0, y0 = np.floor(x[inside]).astype(int), np.floor(y[inside]).astype(int)
    fx, fy = x[inside] - x0, y[inside] - y0
    x1, y1 = np.minimum(x0 + 1, 29), np.minimum(y0 + 1, 39)
    expected = (img[y0, x0] * (1 - fx) + img[y0, x1] * fx) * (1 - fy) + (img[y1, x0] * (1 - fx) + img[y1, x1] * fx) * fy
    np.testing.assert_allclose(got[inside], expected, rtol=1e-5, atol=1e-3)
    far = (x < -1) | (x > 30) | (y < -1) | (y > 40)
    assert far.any() and (got[far] == -1.0).all()


def test_a_static_bonnet_pulls_the_sweep_and_its_body_rows_keep_it_out():
    """The camera's own bonnet over the bottom of both frames (derived overlay): its static texture
    and edge pull the near bins; with the body's rows (pairvo.features.body_mask) they sit out."""
    from pairvo.pipelines.report.derived import BonnetOverlay

    img0, img1, R, t, truth = _pair()
    bonnet = BonnetOverlay(height=0.3, texture=30.0)  # over the near bins; this road's texture is strong
    layer = bonnet.layer((H, W), 0)
    rng = np.random.default_rng(0)
    img0, img1 = bonnet.apply(img0, rng, layer), bonnet.apply(img1, rng, layer)
    rows = np.argmax(layer[0], axis=0) - int(round(0.04 * F))  # as BodyMask.first_rows: a cell of margin
    conf, n = RoadPlaneConfig(), np.array([0.0, 1.0, 0.0])

    def error(body_rows):
        road = photometric_road(img0, img1, K, R, t, n, truth * 1.1, conf, body_rows)
        assert road is not None
        step, _ = photometric_step(road.step[None], road.dist[None], road.sigma[None], np.zeros(1))
        return abs(step[0] / truth - 1)

    assert error(None) > 0.03
    assert error(rows) < 0.01
