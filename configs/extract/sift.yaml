# SIFT (float descriptors) + FLANN randomized k-d forest + PSC-RANSAC. The default preset.
name: sift
seed: 0
detect: {detector: sift, n_features: 2000, normalise: none}
match: {ratio: 0.8, mutual: false, kd_trees: 2, checks: 16}
# 2 trees x 16 checks: 17 ms per pair at 1241x376 (4 x 32: 35 ms), 92 % of the exact ratio-test
# matches, KITTI clip rotation error 0.022 deg against 0.020 deg with 2 x 32 (measured)
# PSC cluster tests loosened from the PscConfig defaults (the ground-support stage stays on, as in
# PscConfig): on rendered traffic the defaults rejected
# whole static surfaces (recall -40 %, park t-dir 11 deg); these keep recall 0.80-0.92 and t-dir
# 1.2-1.3 deg at the same precision (features/README.md, rendered-scene benchmark).
psc: {method: magsac, threshold_px: 1.0, confidence: 0.999, enabled: true,
      isolated_rho: -1.0, bias_z: 20.0, bias_px: 2.0, min_cluster: 15}
job: {chunk_frames: 200}
