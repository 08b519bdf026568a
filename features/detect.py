"""Per-frame work: illumination normalisation, blur score, keypoint detection and description.

Every function takes one (H, W) uint8 grayscale image. OpenCV is used single-threaded by the
batch job (one OpenCV per worker process); nothing here changes OpenCV's thread count.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Annotated

import cv2
import numpy as np

from pairvo.core.config import Range, check_ranges
from pairvo.core.stats import median


class Detector(str, Enum):
    """Keypoint detector + descriptor. SIFT gives float descriptors (FLANN k-d forest), ORB and
    AKAZE binary ones (FLANN LSH)."""

    SIFT = "sift"
    ORB = "orb"
    AKAZE = "akaze"

    @property
    def binary(self) -> bool:
        return self is not Detector.SIFT


class Normalise(str, Enum):
    """Illumination normalisation applied before detection. ``AUTO`` chooses one of ``NONE``,
    ``CLAHE`` and ``BLUR_CLAHE`` per frame from the statistics of the frame and the few before it
    (:func:`choose_normalisation`, :class:`IlluminationChooser`)."""

    NONE = "none"
    CLAHE = "clahe"  # contrast-limited adaptive histogram equalisation (local contrast)
    BLUR_CLAHE = "blur_clahe"  # Gaussian pre-blur (σ ``blur_sigma``), then CLAHE: noise is not stretched
    GAMMA = "gamma"  # global gamma chosen so that the mean intensity maps to ``gamma_target``
    DENOISE_CLAHE = "denoise_clahe"  # non-local-means denoising (strength ``denoise_h``), then CLAHE
    AUTO = "auto"


#: a stable small integer per applied normalisation, for the model's inputs and the pairs table
NORMALISE_CODES = {
    Normalise.NONE: 0,
    Normalise.CLAHE: 1,
    Normalise.BLUR_CLAHE: 2,
    Normalise.GAMMA: 3,
    Normalise.DENOISE_CLAHE: 4,
}


@dataclass(frozen=True)
class DetectConfig:
    """Detection parameters (one preset section ``detect:``)."""

    detector: Detector = Detector.SIFT
    #: cap on keypoints per frame (SIFT/ORB nfeatures; AKAZE keeps the strongest)
    n_features: Annotated[int, Range(ge=8)] = 2000
    normalise: Normalise = Normalise.AUTO  # per frame: CLAHE where dark or flat, nothing in good light
    clahe_clip: Annotated[float, Range(gt=0)] = 3.0  # OpenCV's CLAHE clipLimit
    clahe_tile: Annotated[int, Range(ge=1)] = 8  # CLAHE tile grid (tiles per side)
    blur_sigma: Annotated[float, Range(gt=0)] = 0.7  # BLUR_CLAHE: Gaussian pre-blur σ, px
    gamma_target: Annotated[float, Range(gt=0, lt=1)] = 0.45  # GAMMA: mean intensity / 255 after correction
    denoise_h: Annotated[float, Range(gt=0)] = 7.0  # DENOISE_CLAHE: fastNlMeansDenoising filter strength
    # AUTO (features/README.md, "Illumination" has the measurements that chose these); each
    # statistic is the median over the last auto_window frames, so the choice does not flicker
    auto_dark_level: float = 40.0  # a pixel below this (DN) is dark
    #: more dark pixels than this share: the frame is normalised (CLAHE)
    auto_dark_fraction: Annotated[float, Range(ge=0, le=1)] = 0.35
    auto_min_range: float = 80.0  # or a 2–98 % intensity range below this (fog, dusk, flat light)
    auto_noise: float = 5.0  # and pre-blurred when its noise, stretched to the full range, exceeds this (DN)
    auto_window: Annotated[int, Range(ge=1)] = 5  # frames (this one and the readable ones before it)
    sift_contrast: float = 0.04  # SIFT contrastThreshold (OpenCV default); lower finds more at night
    sift_edge: float = 10.0  # SIFT edgeThreshold (OpenCV default)
    orb_fast: int = 20  # ORB fastThreshold (OpenCV default)
    akaze_threshold: float = 0.001  # AKAZE detector response threshold (OpenCV default)

    def __post_init__(self):
        object.__setattr__(self, "detector", Detector(self.detector))
        object.__setattr__(self, "normalise", Normalise(self.normalise))
        check_ranges(self)


@dataclass(frozen=True)
class FrameStats:
    """What the automatic normalisation looks at in one frame (intensities in DN, 0–255).

    ``brightness``: the mean; ``dark_fraction``: the share of pixels below ``auto_dark_level``
    (robust to the few bright lamps and headlights that lift a night frame's mean); ``noise``:
    Immerkær's (1996) estimate of the noise σ (texture raises it a little); ``dynamic_range``:
    the 2 %–98 % intensity range."""

    brightness: float
    dark_fraction: float
    noise: float
    dynamic_range: float

    @property
    def stretched_noise(self) -> float:
        """The noise σ after stretching the dynamic range to the full 255 DN: what a contrast
        normalisation would make of it."""
        return self.noise * 255.0 / max(self.dynamic_range, 1.0)


#: Immerkær's mask: the difference of two Laplacians, blind to linear ramps in the image
_NOISE_MASK = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)


def frame_stats(img: np.ndarray, dark_level: float = 40.0) -> FrameStats:
    """:class:`FrameStats` of (H, W) uint8 ``img``; a pixel below ``dark_level`` DN counts as dark."""
    n = max(img.size, 1)
    hist = np.bincount(img.ravel(), minlength=256).astype(np.float64)
    cdf = np.cumsum(hist) / n
    lo, hi = np.searchsorted(cdf, 0.02), np.searchsorted(cdf, 0.98)
    mean = float(hist @ np.arange(256) / n)
    dark = float(hist[: int(np.ceil(dark_level))].sum() / n)
    if min(img.shape[:2]) < 3:
        return FrameStats(mean, dark, 0.0, float(hi - lo))
    conv = cv2.filter2D(img, cv2.CV_32F, _NOISE_MASK)[1:-1, 1:-1]
    noise = float(np.sqrt(np.pi / 2.0) * np.abs(conv).mean() / 6.0)
    return FrameStats(mean, dark, noise, float(hi - lo))


def choose_normalisation(stats: FrameStats | list[FrameStats], conf: DetectConfig) -> Normalise:
    """The normalisation a frame gets: ``conf.normalise`` itself unless it is ``AUTO``, which
    leaves a well-lit frame alone, applies CLAHE to a dark or flat one, and a light pre-blur
    before it where the stretched noise would exceed ``auto_noise``. Given a list (the frame and
    the ones before it), each statistic is its median over the list."""
    if conf.normalise is not Normalise.AUTO:
        return conf.normalise
    window = stats if isinstance(stats, list) else [stats]
    if not window:
        raise ValueError("choose_normalisation needs at least one frame's statistics")
    dark = float(median([s.dark_fraction for s in window]))
    dynamic_range = float(median([s.dynamic_range for s in window]))
    if dark <= conf.auto_dark_fraction and dynamic_range >= conf.auto_min_range:
        return Normalise.NONE
    noise = float(median([s.stretched_noise for s in window]))
    return Normalise.BLUR_CLAHE if noise > conf.auto_noise else Normalise.CLAHE


class IlluminationChooser:
    """The per-sequence state of ``AUTO``: the statistics of the last ``auto_window`` readable
    frames. One per stream (``PairStream``) or batch chunk, warmed up with the frames before the
    chunk's first (:meth:`push`), so the batch job and streaming choose alike.

    >>> chooser = IlluminationChooser(conf)                       # doctest: +SKIP
    >>> image, method, stats = normalise_illumination(frame, conf, chooser)
    """

    def __init__(self, conf: DetectConfig):
        self.conf = conf
        self.window: list[FrameStats] = []

    def push(self, stats: FrameStats) -> None:
        """Add a frame's statistics (the window keeps the last ``auto_window``)."""
        self.window = (self.window + [stats])[-self.conf.auto_window :]

    def choose(self, stats: FrameStats) -> Normalise:
        """Push ``stats`` and choose for its frame from the window."""
        self.push(stats)
        return choose_normalisation(self.window, self.conf)


def apply_normalisation(img: np.ndarray, method: Normalise, conf: DetectConfig) -> np.ndarray:
    """(H, W) uint8 → (H, W) uint8 after ``method`` (not ``AUTO``), with ``conf``'s parameters;
    ``img`` itself for ``NONE``."""
    if method is Normalise.AUTO:
        raise ValueError("apply_normalisation needs a concrete method; choose_normalisation picks one for AUTO")
    if method is Normalise.NONE:
        return img
    if method is Normalise.GAMMA:
        mean = float(img.mean()) / 255.0
        if mean <= 0.0 or mean >= 1.0:  # black or white frame: nothing to correct
            return img
        gamma = np.log(conf.gamma_target) / np.log(mean)
        lut = np.clip(255.0 * (np.arange(256) / 255.0) ** gamma + 0.5, 0, 255).astype(np.uint8)
        return cv2.LUT(img, lut)
    if method is Normalise.BLUR_CLAHE:
        img = cv2.GaussianBlur(img, (0, 0), conf.blur_sigma)
    elif method is Normalise.DENOISE_CLAHE:
        img = cv2.fastNlMeansDenoising(img, None, h=conf.denoise_h, templateWindowSize=7, searchWindowSize=21)
    clahe = cv2.createCLAHE(clipLimit=conf.clahe_clip, tileGridSize=(conf.clahe_tile, conf.clahe_tile))
    return clahe.apply(img)


def normalise_illumination(
    img: np.ndarray, conf: DetectConfig, chooser: IlluminationChooser | None = None
) -> tuple[np.ndarray, Normalise, FrameStats]:
    """(H, W) uint8 → (the normalised (H, W) uint8 image, the method applied, the frame's statistics).
    ``chooser`` carries ``AUTO``'s window over a sequence; without one the frame is judged alone."""
    stats = frame_stats(img, conf.auto_dark_level)
    method = chooser.choose(stats) if chooser is not None else choose_normalisation(stats, conf)
    return apply_normalisation(img, method, conf), method, stats


def blur_score(img: np.ndarray) -> float:
    """Variance of the Laplacian of (H, W) uint8 — low means blurred or textureless (Pech-Pacheco 2000)."""
    # int16 holds the 3×3 Laplacian of uint8 exactly; meanStdDev accumulates in double
    return float(cv2.meanStdDev(cv2.Laplacian(img, cv2.CV_16S))[1][0, 0] ** 2)


def make_detector(conf: DetectConfig) -> cv2.Feature2D:
    """An OpenCV Feature2D for ``conf`` (in OpenCV 5 AKAZE lives in ``cv2.xfeatures2d``)."""
    if conf.detector is Detector.SIFT:
        return cv2.SIFT.create(
            nfeatures=conf.n_features, contrastThreshold=conf.sift_contrast, edgeThreshold=conf.sift_edge
        )
    if conf.detector is Detector.ORB:
        return cv2.ORB.create(nfeatures=conf.n_features, fastThreshold=conf.orb_fast)
    akaze = getattr(cv2, "AKAZE_create", None) or cv2.xfeatures2d.AKAZE.create
    return akaze(threshold=conf.akaze_threshold)


@dataclass
class Keypoints:
    """Keypoints of one frame as arrays (N = number of keypoints).

    ``pt`` (N, 2) float32 pixels (u, v); ``size``, ``angle``, ``response`` (N,) float32;
    ``octave`` (N,) int16 (OpenCV's packed octave unpacked to the octave index);
    ``desc`` (N, D) float32 for SIFT or (N, B) uint8 for binary descriptors.
    """

    pt: np.ndarray
    size: np.ndarray
    angle: np.ndarray
    response: np.ndarray
    octave: np.ndarray
    desc: np.ndarray

    def __len__(self) -> int:
        return len(self.pt)

    @classmethod
    def empty(cls, binary: bool) -> Keypoints:
        z = np.zeros(0, np.float32)
        desc = np.zeros((0, 32), np.uint8) if binary else np.zeros((0, 128), np.float32)
        return cls(np.zeros((0, 2), np.float32), z, z.copy(), z.copy(), np.zeros(0, np.int16), desc)


def _unpack_octave(octave: np.ndarray, detector: Detector) -> np.ndarray:
    if detector is Detector.SIFT:  # SIFT packs octave in the low byte as a signed int8
        o = (octave & 255).astype(np.int16)
        return np.where(o >= 128, o - 256, o).astype(np.int16)
    return octave.astype(np.int16)


def detect_and_describe(img: np.ndarray, conf: DetectConfig, detector: cv2.Feature2D | None = None) -> Keypoints:
    """Detect and describe (H, W) uint8 (already normalised). Keypoints are sorted by response,
    strongest first (ties by position) so the output does not depend on OpenCV's internal order."""
    detector = detector or make_detector(conf)
    kps, desc = detector.detectAndCompute(img, None)
    if desc is None or not kps:
        return Keypoints.empty(conf.detector.binary)
    pt = np.array([k.pt for k in kps], np.float32).reshape(-1, 2)
    response = np.array([k.response for k in kps], np.float32)
    order = np.lexsort((pt[:, 0], pt[:, 1], -response))
    if conf.detector is Detector.AKAZE and len(order) > conf.n_features:
        order = order[: conf.n_features]
    size = np.array([k.size for k in kps], np.float32)
    angle = np.array([k.angle for k in kps], np.float32)
    octave = _unpack_octave(np.array([k.octave for k in kps], np.int64), conf.detector)
    desc = desc.astype(np.uint8 if conf.detector.binary else np.float32, copy=False)
    return Keypoints(
        pt[order], size[order], angle[order], response[order], octave[order], np.ascontiguousarray(desc[order])
    )
