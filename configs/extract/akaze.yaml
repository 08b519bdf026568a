# AKAZE (binary M-LDB, nonlinear scale space; cv2.xfeatures2d in OpenCV 5) + FLANN LSH + PSC-RANSAC.
name: akaze
seed: 0
detect: {detector: akaze, n_features: 2000, normalise: none, akaze_threshold: 0.001}
match: {ratio: 0.8, mutual: false, lsh_tables: 6, lsh_key_size: 12, lsh_probe: 1, checks: 32}
psc: {method: magsac, threshold_px: 1.0, confidence: 0.999, enabled: true}
job: {chunk_frames: 200}
