# SIFT (float descriptors) + FLANN randomized k-d forest + PSC-RANSAC. The default preset.
name: sift
seed: 0
detect: {detector: sift, n_features: 2000, normalise: auto}
match: {ratio: 0.8, mutual: false, kd_trees: 2, checks: 16}
# 2 trees x 16 checks: 17 ms per pair at 1241x376 (4 x 32: 35 ms), 92 % of the exact ratio-test
# matches, KITTI clip rotation error 0.022 deg against 0.020 deg with 2 x 32 (measured)
# PSC cluster tests loosened from the PscConfig defaults, which on rendered traffic rejected
# whole static surfaces (recall -40 %); the ground-support stage stays on. Rendered scenes,
# open_road / park / night: precision 0.978 / 0.979 / 0.945, recall 0.81 / 0.87 / 0.74, t-dir
# 0.26 / 0.40 / 1.00 deg (2026-12-15; features/README.md, benchmarks/results/features.json).
psc: {method: magsac, threshold_px: 1.0, confidence: 0.999, enabled: true,
      isolated_rho: -1.0, bias_z: 20.0, bias_px: 2.0, min_cluster: 15}
job: {chunk_frames: 200}
