"""Image pair → matched-pair table: detection, FLANN matching, PSC-RANSAC, Parquet schema and IO."""

from .clustering import DensityPeaks, density_peaks
from .detect import DetectConfig, Detector, Keypoints, Normalise, blur_score, detect_and_describe, make_detector
from .match import MatchConfig, Matches, match_descriptors
from .pair import FeatureConfig, FrameFeatures, PairResult, PairStream, describe_frame, match_pair
from .psc_ransac import PscConfig, PscResult, psc_ransac
from .schema import MATCHES, PAIRS, SCHEMA_VERSION, PairStatus
from .two_view import EssentialFit, EssentialMethod, fit_essential

__all__ = [
    "DensityPeaks",
    "DetectConfig",
    "Detector",
    "EssentialFit",
    "EssentialMethod",
    "FeatureConfig",
    "FrameFeatures",
    "Keypoints",
    "MATCHES",
    "MatchConfig",
    "Matches",
    "Normalise",
    "PAIRS",
    "PairResult",
    "PairStatus",
    "PairStream",
    "PscConfig",
    "PscResult",
    "SCHEMA_VERSION",
    "blur_score",
    "density_peaks",
    "describe_frame",
    "detect_and_describe",
    "fit_essential",
    "make_detector",
    "match_descriptors",
    "match_pair",
    "psc_ransac",
]
