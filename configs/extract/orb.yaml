# ORB (binary) + FLANN LSH + PSC-RANSAC: about 10x cheaper detection than SIFT.
name: orb
seed: 0
detect: {detector: orb, n_features: 2000, normalise: none}
match: {ratio: 0.8, mutual: false, lsh_tables: 6, lsh_key_size: 12, lsh_probe: 1, checks: 32}
psc: {method: magsac, threshold_px: 1.0, confidence: 0.999, enabled: true}
job: {chunk_frames: 200}
