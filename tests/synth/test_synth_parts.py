"""The renderer's pieces that need no GL context: PNG encoding, flow, photometry, mesh winding, config."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pairvo.core.errors import ConfigError
from pairvo.pipelines.synth import load_synth_preset, static_flow
from pairvo.pipelines.synth.meshes import blob, box, car_mesh, cyclist_mesh, pedestrian_mesh, prism, yaw_matrix
from pairvo.pipelines.synth.photometry import expose, lens_blur, tone_table
from pairvo.pipelines.synth.textures import Material
from pairvo.pipelines.synth.writer import encode_png


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("huffman_only", [False, True])
def test_encode_png_is_lossless(dtype, huffman_only):
    rng = np.random.default_rng(0)
    img = rng.integers(0, np.iinfo(dtype).max + 1, (37, 53), dtype=dtype)
    img[5:20, 10:40] = 7  # flat runs as well as noise
    back = cv2.imdecode(np.frombuffer(encode_png(img, huffman_only), np.uint8), cv2.IMREAD_UNCHANGED)
    assert back.dtype == dtype and np.array_equal(back, img)


def test_encode_png_refuses_colour_and_float():
    with pytest.raises(ValueError, match="uint8 or uint16"):
        encode_png(np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8 or uint16"):
        encode_png(np.zeros((4, 4), np.float32))


def _poses():
    a, b = np.eye(4), np.eye(4)
    c, s = np.cos(0.03), np.sin(0.03)
    b[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    b[:3, 3] = [0.2, 0.01, 1.5]
    return a, b


def test_fast_static_flow_agrees_with_the_precise_one():
    K = load_synth_preset("open_road").camera.intrinsics()
    rng = np.random.default_rng(1)
    depth = rng.uniform(4.0, 80.0, (K.height, K.width)).astype(np.float32)
    depth[:30] = 0  # sky
    a, b = _poses()
    exact = static_flow(depth, K, a, b)
    fast = static_flow(depth, K, a, b, precise=False)
    assert np.array_equal(np.isnan(exact), np.isnan(fast))
    assert np.nanmax(np.abs(exact - fast)) < 1e-3
    coarse = static_flow(depth, K, a, b, precise=False, step=2)
    assert coarse.shape == ((K.height + 1) // 2, (K.width + 1) // 2, 2)
    assert np.nanmax(np.abs(coarse - exact[::2, ::2])) < 1e-3


def test_expose_tone_table_matches_the_curve():
    conf = load_synth_preset("night").photometry
    x = np.linspace(0.0, 1.0, 2001)
    curve = np.clip((x - conf.black_level) / (1 - conf.black_level), 0, 1) ** (1 / conf.gamma)
    want = np.round(255 * (conf.contrast * curve + (1 - conf.contrast) * 0.04))
    got = tone_table(conf.black_level, conf.gamma, conf.contrast)[np.round(x * 65535).astype(int)]
    assert np.abs(got.astype(int) - want).max() <= 1  # the table quantises the signal to 1/65535
    rad = np.linspace(0, 0.4, 620 * 188, dtype=np.float32).reshape(188, 620)
    one = expose(rad, conf, np.random.default_rng(4))
    assert one.dtype == np.uint8 and np.array_equal(one, expose(rad, conf, np.random.default_rng(4)))


def test_lens_blur_labels_every_pixel_an_object_reaches():
    rad = np.zeros((20, 20), np.float32)
    ids = np.zeros((20, 20), np.uint16)
    rad[8:12, 8:12], ids[8:12, 8:12] = 1.0, 3
    out, out_ids = lens_blur(rad, ids, 0.5)
    assert not (out[out_ids == 0] > 0).any()
    assert (out_ids[7:13, 7:13] == 3).all() and out_ids.sum() == 3 * 36
    same, same_ids = lens_blur(rad, ids, 0.0)
    assert same is rad and same_ids is ids


@pytest.mark.parametrize(
    "mesh",
    [
        lambda rng: box(np.array([1.0, 0, 2]), (0.5, 2.0, 3.0), yaw_matrix(0.7), Material.BRICK),
        lambda rng: prism(np.array([0.0, 0, 5]), 0.3, 4.0, 7, Material.BARK),
        lambda rng: blob(np.array([2.0, -3, 1]), np.array([1.0, 0.8, 1.3]), Material.FOLIAGE, rng),
        lambda rng: car_mesh(),
        lambda rng: pedestrian_mesh(),
        lambda rng: cyclist_mesh(),
    ],
)
def test_meshes_are_wound_one_way_for_back_face_culling(mesh):
    """Every triangle is wound clockwise seen from outside; the renderer culls the other side."""
    v = mesh(np.random.default_rng(2))
    p = v[:, 0:3].astype(np.float64).reshape(-1, 3, 3)
    wind = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n = v[0::3, 3:6].astype(np.float64)
    assert (np.einsum("ij,ij->i", wind, n) <= 1e-9).all()


def test_blob_normals_point_outwards():
    centre = np.array([2.0, -3, 1])
    v = blob(centre, np.array([1.0, 0.8, 1.3]), Material.FOLIAGE, np.random.default_rng(3))
    p = v[:, 0:3].astype(np.float64).reshape(-1, 3, 3)
    assert (np.einsum("ij,ij->i", v[0::3, 3:6], p.mean(1) - centre) > 0).all()


@pytest.mark.parametrize(
    "section,key,value",
    [
        ("photometry", "psf_sigma", 1.5),
        ("camera", "ground_aniso", 0),
        ("scene", "object_macro", 2.0),
    ],
)
def test_new_settings_are_validated(section, key, value):
    with pytest.raises(ConfigError, match=key):
        load_synth_preset("park", overrides={section: {key: value}})
