# AKAZE (binary M-LDB, nonlinear scale space; cv2.xfeatures2d in OpenCV 5) + FLANN LSH + PSC-RANSAC.
name: akaze
seed: 0
detect: {detector: akaze, n_features: 2000, normalise: auto, akaze_threshold: 0.001}
match: {ratio: 0.8, mutual: false, lsh_tables: 6, lsh_key_size: 12, lsh_probe: 1, checks: 32}
# PSC cluster tests loosened from the PscConfig defaults, which on rendered traffic rejected
# whole static surfaces (recall -40 %); the ground-support stage stays on. Rendered scenes
# (measured with the sift preset), open_road / park / night: precision 0.978 / 0.979 / 0.945, recall 0.81 / 0.87 / 0.74, t-dir
# 0.26 / 0.40 / 1.00 deg (2026-12-15; features/README.md, benchmarks/results/features.json).
psc: {method: magsac, threshold_px: 1.0, confidence: 0.999, enabled: true,
      isolated_rho: -1.0, bias_z: 20.0, bias_px: 2.0, min_cluster: 15}
job: {chunk_frames: 200}
