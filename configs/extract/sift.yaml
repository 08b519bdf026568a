# SIFT (float descriptors) + FLANN randomized k-d forest + PSC-RANSAC. The default preset.
name: sift
seed: 0
detect: {detector: sift, n_features: 2000, normalise: none}
match: {ratio: 0.8, mutual: false, kd_trees: 4, checks: 32}
psc: {method: magsac, threshold_px: 1.0, confidence: 0.999, enabled: true}
job: {chunk_frames: 200}
