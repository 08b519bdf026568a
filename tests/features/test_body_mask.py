"""The camera's own vehicle in view (``pairvo.features.body_mask``): found where it is, and nowhere else."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pairvo.features.body_mask import MIN_MOVING, WINDOW, BodyMask, static_cells
from pairvo.pipelines.report.derived import BonnetOverlay

H, W, F = 188, 620, 360.0  # KITTI at half size


def _world(n: int, step_px: float = 4.0, seed: int = 0) -> list[np.ndarray]:
    """``n`` frames of a textured world sliding down and sideways by ``step_px`` a frame (everything moves)."""
    rng = np.random.default_rng(seed)
    big = cv2.GaussianBlur(rng.uniform(0, 255, (H + 400, W + 400)).astype(np.float32), (0, 0), 1.5)
    out = []
    for i in range(n):
        M = np.float32([[1, 0, -200 + 0.5 * step_px * i], [0, 1, -200 + step_px * i]])
        out.append(np.clip(cv2.warpAffine(big, M, (W, H)), 0, 255).astype(np.uint8))
    return out


def _with_bonnet(frames: list[np.ndarray], bonnet: BonnetOverlay, seed: int = 0):
    layer = bonnet.layer((H, W), seed)
    rng = np.random.default_rng(seed + 1)
    return [bonnet.apply(f, rng, layer) for f in frames], layer[0]


def _run(frames: list[np.ndarray]) -> tuple[BodyMask, list[np.ndarray | None]]:
    body, rows = BodyMask(F), []
    for a, b in zip(frames[:-1], frames[1:]):
        body.push(a, b)
        rows.append(body.first_rows())
    return body, rows


def test_a_static_bonnet_is_found_where_it_is_after_enough_moving_pairs():
    frames, mask = _with_bonnet(_world(WINDOW + 6), BonnetOverlay())
    _, rows = _run(frames)
    assert all(r is None for r in rows[: MIN_MOVING - 1])  # causal: judged only after MIN_MOVING moving pairs
    found = rows[-1]
    assert found is not None and found.shape == (W,)
    edge = np.argmax(mask, axis=0)  # the bonnet's first row per column
    cell = int(round(0.04 * F))
    middle = slice(W // 4, 3 * W // 4)
    # on the bonnet's top edge, with the one cell of margin above it and no more than two cells
    assert np.all(found[middle] <= edge[middle]), (found[middle] - edge[middle]).max()
    assert np.all(found[middle] >= edge[middle] - 3 * cell), (edge[middle] - found[middle]).max()


def test_nothing_is_found_without_a_body_or_with_a_narrow_static_strip():
    frames = _world(WINDOW + 4)
    assert all(r is None for r in _run(frames)[1])
    strip = [f.copy() for f in frames]
    for f in strip:  # one cell-wide static column at the bottom (a lane line running along the flow)
        f[H - 40 :, 300:314] = frames[0][H - 40 :, 300:314]
    assert all(r is None for r in _run(strip)[1])


def test_a_standing_camera_judges_nothing():
    """A car at rest sees its whole view static: those pairs are not moving and judge no cell."""
    still = _world(1)[0]
    rng = np.random.default_rng(3)
    frames = [np.clip(still + rng.normal(0, 1.0, still.shape), 0, 255).astype(np.uint8) for _ in range(WINDOW + 4)]
    frames, _ = _with_bonnet(frames, BonnetOverlay())
    body, rows = _run(frames)
    assert sum(body.pairs) == 0 and all(r is None for r in rows)


def test_the_mask_is_the_last_window_of_pairs_alone():
    """What a batch chunk relies on: a fresh mask fed only the last WINDOW pairs ends in the same state."""
    frames, _ = _with_bonnet(_world(WINDOW + 12), BonnetOverlay())
    whole, _ = _run(frames)
    tail, _ = _run(frames[-(WINDOW + 1) :])
    assert np.array_equal(whole.first_rows(), tail.first_rows())


def test_static_cells_sees_the_same_pixels_as_static_and_a_moved_texture_as_not():
    a, b = _world(2, step_px=6.0)
    textured, static = static_cells(a, a, F)
    assert textured.mean() > 0.9 and np.array_equal(static, textured)
    textured, static = static_cells(a, b, F)
    assert textured.mean() > 0.9 and static.mean() < 0.05


@pytest.mark.parametrize("shape", [(H, W), (2 * H, 2 * W)])
def test_the_bonnet_overlay_is_the_same_body_every_frame_and_at_any_size(shape):
    bonnet = BonnetOverlay()
    mask, body = bonnet.layer(shape, 0)
    again = bonnet.layer(shape, 0)
    assert np.array_equal(mask, again[0]) and np.array_equal(body, again[1])
    assert abs(mask[:, shape[1] // 2].mean() - bonnet.height) < 0.01  # covers its share at the middle
    assert mask[:, 0].mean() < mask[:, shape[1] // 2].mean()  # its edge falls towards the sides
