"""Per-frame illumination handling: the frame statistics and the automatic choice."""

import dataclasses

import cv2
import numpy as np
import pytest

from pairvo.core.errors import ConfigError
from pairvo.features.detect import (
    DetectConfig,
    IlluminationChooser,
    Normalise,
    apply_normalisation,
    choose_normalisation,
    frame_stats,
    normalise_illumination,
)
from pairvo.features.pair import FeatureConfig, PairStream


def textured(seed: int = 0, shape=(188, 620)) -> np.ndarray:
    """A day-like frame: smooth texture over the whole 0–255 range."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.uniform(0, 255, shape).astype(np.float32), (0, 0), 3.0)
    img = (img - img.min()) / (img.max() - img.min()) * 230 + 10
    return img.astype(np.uint8)


def darkened(img: np.ndarray, gain: float, noise: float, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(img * gain + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)


def test_noise_estimate_recovers_known_sigma():
    rng = np.random.default_rng(0)
    flat = np.clip(128 + rng.normal(0, 4.0, (200, 300)), 0, 255).astype(np.uint8)
    assert frame_stats(flat).noise == pytest.approx(4.0, rel=0.1)
    assert frame_stats(np.full((50, 60), 90, np.uint8)).noise == 0.0


def test_stats_brightness_and_range():
    img = np.zeros((100, 100), np.uint8)
    img[:, 50:] = 200
    s = frame_stats(img)
    assert s.brightness == pytest.approx(100.0)
    assert s.dark_fraction == pytest.approx(0.5)
    assert frame_stats(img, dark_level=0).dark_fraction == 0.0
    assert s.dynamic_range == 200.0
    assert s.stretched_noise == pytest.approx(s.noise * 255 / 200)


def test_bright_frame_left_alone_and_dark_frame_normalised():
    conf = DetectConfig()  # AUTO is the default
    day = textured()
    out, method, _ = normalise_illumination(day, conf)
    assert method is Normalise.NONE and out is day  # untouched, not even copied
    night = darkened(day, 0.12, 2.5)
    out, method, stats = normalise_illumination(night, conf)
    assert stats.dark_fraction > conf.auto_dark_fraction
    assert method in (Normalise.CLAHE, Normalise.BLUR_CLAHE)
    assert frame_stats(out).dynamic_range > 3 * stats.dynamic_range


def test_noisy_dark_frame_is_pre_blurred_clean_one_is_not():
    conf = DetectConfig()
    day = textured()
    assert choose_normalisation(frame_stats(darkened(day, 0.1, 3.0)), conf) is Normalise.BLUR_CLAHE
    assert choose_normalisation(frame_stats(darkened(day, 0.25, 0.0)), conf) is Normalise.CLAHE


def test_flat_bright_frame_gets_contrast():
    conf = DetectConfig()
    fog = (textured() * 0.2 + 150).astype(np.uint8)  # bright, but a range of ~46 DN
    assert choose_normalisation(frame_stats(fog), conf) is Normalise.CLAHE


def test_fixed_choice_overrides_auto_and_apply_needs_a_concrete_method():
    day = textured()
    conf = DetectConfig(normalise="clahe")
    assert choose_normalisation(frame_stats(day), conf) is Normalise.CLAHE
    with pytest.raises(ValueError):
        apply_normalisation(day, Normalise.AUTO, conf)
    for method in Normalise:
        if method is not Normalise.AUTO:
            out = apply_normalisation(day, method, conf)
            assert out.shape == day.shape and out.dtype == np.uint8


def test_a_few_bright_lamps_do_not_make_a_night_frame_day():
    """Saturated lamps lift a night frame's mean to day levels; its dark share stays night's."""
    conf = DetectConfig()
    night = darkened(textured(), 0.15, 2.0)
    night[:, :140] = 255  # lamps, headlights: 23 % of the frame saturated
    stats = frame_stats(night)
    assert stats.brightness > 70
    assert choose_normalisation(stats, conf) is not Normalise.NONE


def test_window_keeps_one_odd_frame_from_flipping_the_choice():
    conf = DetectConfig()
    chooser = IlluminationChooser(conf)
    night, day = darkened(textured(), 0.12, 2.5), textured()
    methods = [chooser.choose(frame_stats(img)) for img in [night] * 4 + [day] + [night] * 2]
    assert all(m is Normalise.BLUR_CLAHE for m in methods)  # the lone bright frame too
    methods = [chooser.choose(frame_stats(day)) for _ in range(5)]
    assert methods[0] is Normalise.BLUR_CLAHE and set(methods[1:]) == {Normalise.NONE}  # switches once
    assert len(chooser.window) == conf.auto_window


@pytest.mark.parametrize(
    "bad",
    [
        {"clahe_clip": 0.0},
        {"blur_sigma": -1.0},
        {"clahe_tile": 0},
        {"denoise_h": 0},
        {"auto_window": 0},
        {"auto_dark_fraction": 1.5},
    ],
)
def test_bad_parameters_are_config_errors(bad):
    with pytest.raises(ConfigError):
        DetectConfig(**bad)


def test_dusk_switches_as_the_light_falls_and_the_pair_records_it():
    """A sequence whose light falls frame by frame: the first frames are left alone, the last
    ones normalised, and every pair row says which method each of its frames got."""
    conf = FeatureConfig()
    K = np.array([[500.0, 0, 310], [0, 500, 94], [0, 0, 1]])
    stream = PairStream(K, conf)
    day = textured(3)
    rows = []
    for i, gain in enumerate(np.linspace(1.0, 0.1, 8)):
        shifted = np.roll(day, 2 * i, axis=1)
        r = stream.push(darkened(shifted, gain, 1.0 + 2 * (1 - gain), seed=i), i, i / 10)
        if r is not None:
            rows.append(r.row)
    assert rows[0]["norm0"] == "none" and rows[0]["norm_clip0"] == 0.0
    assert rows[-1]["norm1"] in ("clahe", "blur_clahe")
    assert rows[-1]["norm_clip1"] == conf.detect.clahe_clip
    methods = [r["norm1"] for r in rows]
    first_normalised = next(i for i, m in enumerate(methods) if m != "none")
    assert all(m != "none" for m in methods[first_normalised:])  # once dark, it stays normalised
    assert all(np.isfinite(r["noise1"]) and r["range1"] > 0 for r in rows)
    none_conf = dataclasses.replace(conf, detect=dataclasses.replace(conf.detect, normalise=Normalise.NONE))
    assert none_conf.fingerprint() != conf.fingerprint()
