"""Per-frame work: illumination normalisation, blur score, keypoint detection and description.

Every function takes one (H, W) uint8 grayscale image. OpenCV is used single-threaded by the
batch job (one OpenCV per worker process); nothing here changes OpenCV's thread count.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import cv2
import numpy as np

from pipelines.errors import ConfigError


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
    """Illumination normalisation applied before detection."""

    NONE = "none"
    CLAHE = "clahe"    # contrast-limited adaptive histogram equalisation (local contrast)
    GAMMA = "gamma"    # global gamma chosen so that the mean intensity maps to ``gamma_target``


@dataclass(frozen=True)
class DetectConfig:
    """Detection parameters (one preset section ``detect:``)."""

    detector: Detector = Detector.SIFT
    n_features: int = 2000          # cap on keypoints per frame (SIFT/ORB nfeatures; AKAZE keeps the strongest)
    normalise: Normalise = Normalise.NONE
    clahe_clip: float = 2.0         # OpenCV's CLAHE clipLimit
    clahe_tile: int = 8             # CLAHE tile grid (tiles per side)
    gamma_target: float = 0.45      # GAMMA: mean intensity / 255 after correction
    sift_contrast: float = 0.04     # SIFT contrastThreshold (OpenCV default); lower finds more at night
    sift_edge: float = 10.0         # SIFT edgeThreshold (OpenCV default)
    orb_fast: int = 20              # ORB fastThreshold (OpenCV default)
    akaze_threshold: float = 0.001  # AKAZE detector response threshold (OpenCV default)

    def __post_init__(self):
        object.__setattr__(self, "detector", Detector(self.detector))
        object.__setattr__(self, "normalise", Normalise(self.normalise))
        if self.n_features < 8:
            raise ConfigError(f"detect.n_features must be >= 8, got {self.n_features}")
        if not 0.0 < self.gamma_target < 1.0:
            raise ConfigError(f"detect.gamma_target must be in (0, 1), got {self.gamma_target}")


def normalise_illumination(img: np.ndarray, conf: DetectConfig) -> np.ndarray:
    """(H, W) uint8 → (H, W) uint8 after the configured normalisation (a copy, or ``img`` for NONE)."""
    if conf.normalise is Normalise.CLAHE:
        clahe = cv2.createCLAHE(clipLimit=conf.clahe_clip, tileGridSize=(conf.clahe_tile, conf.clahe_tile))
        return clahe.apply(img)
    if conf.normalise is Normalise.GAMMA:
        mean = float(img.mean()) / 255.0
        if mean <= 0.0 or mean >= 1.0:  # black or white frame: nothing to correct
            return img
        gamma = np.log(conf.gamma_target) / np.log(mean)
        lut = np.clip(255.0 * (np.arange(256) / 255.0) ** gamma + 0.5, 0, 255).astype(np.uint8)
        return cv2.LUT(img, lut)
    return img


def blur_score(img: np.ndarray) -> float:
    """Variance of the Laplacian of (H, W) uint8 — low means blurred or textureless (Pech-Pacheco 2000)."""
    # int16 holds the 3×3 Laplacian of uint8 exactly; meanStdDev accumulates in double
    return float(cv2.meanStdDev(cv2.Laplacian(img, cv2.CV_16S))[1][0, 0] ** 2)


def brightness(img: np.ndarray) -> float:
    """Mean intensity of (H, W) uint8, 0–255."""
    return float(img.mean())


def make_detector(conf: DetectConfig) -> cv2.Feature2D:
    """An OpenCV Feature2D for ``conf`` (in OpenCV 5 AKAZE lives in ``cv2.xfeatures2d``)."""
    if conf.detector is Detector.SIFT:
        return cv2.SIFT_create(nfeatures=conf.n_features, contrastThreshold=conf.sift_contrast,
                               edgeThreshold=conf.sift_edge)
    if conf.detector is Detector.ORB:
        return cv2.ORB_create(nfeatures=conf.n_features, fastThreshold=conf.orb_fast)
    akaze = getattr(cv2, "AKAZE_create", None) or cv2.xfeatures2d.AKAZE_create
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
    def empty(cls, binary: bool) -> "Keypoints":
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
    return Keypoints(pt[order], size[order], angle[order], response[order], octave[order],
                     np.ascontiguousarray(desc[order]))
