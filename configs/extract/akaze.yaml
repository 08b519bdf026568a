# AKAZE (binary M-LDB, nonlinear scale space; cv2.xfeatures2d in OpenCV 5) + FLANN LSH + PSC-RANSAC.
name: akaze
seed: 0
detect: {detector: akaze, n_features: 2000, normalise: none, akaze_threshold: 0.001}
match: {ratio: 0.8, mutual: false, lsh_tables: 6, lsh_key_size: 12, lsh_probe: 1, checks: 32}
# PSC cluster tests loosened from the PscConfig defaults (the ground-support stage stays on, as in
# PscConfig): on rendered traffic the defaults rejected
# whole static surfaces (recall -40 %, park t-dir 11 deg); these keep recall 0.80-0.92 and t-dir
# 1.2-1.3 deg at the same precision (features/README.md, rendered-scene benchmark).
psc: {method: magsac, threshold_px: 1.0, confidence: 0.999, enabled: true,
      isolated_rho: -1.0, bias_z: 20.0, bias_px: 2.0, min_cluster: 15}
job: {chunk_frames: 200}
