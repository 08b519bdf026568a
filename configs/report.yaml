# scenario-report --config report --out DIR   (or --config PATH.yaml; relative paths are taken from the
# working directory; checked by pipelines/report/config.py: an unknown key names the closest valid one)
# Every method on every scenario and on real KITTI: the generalization report.
features: outputs/demo/features        # Parquet dataset with train/val/test sequences of each scenario
runs: outputs/runs                     # trained models (reused when their fingerprint matches)
train_scenarios: [open_road, park, night, all]   # one model of each method per entry
test_scenarios: [open_road, park, night]         # synthetic test splits (the matrix's columns)
real:
  clips:                               # {test set name: real KITTI clip folder}: each a test set ("real") scored by
                                       # every method, with its road-cue ratio and its own real-data goals (read in
                                       # place, never copied; a name: lower-case letters, digits and _)
    kitti_06: ../shared/data/kitti/06-clip   # real KITTI 06, frames 0-50: a suburban street, about 60 m
    kitti_01: ../shared/data/kitti/01-clip   # real KITTI 01, frames 0-50: a highway on-ramp at about 20 m/s
  scale: 0.5                           # resized to the renderer's resolution (620x188 class)
  derived_night: true                  # also derived-night copies of the FIRST clip only (kitti_06; "derived";
                                       # pairvo.pipelines.report.derived.NIGHT_VARIANTS):
                                       # true = both, false = none, or a list of names:
                                       # derived_night_dim (darkened, gain-noised, blurred) and
                                       # derived_night_lit (headlight cone, street-lamp pools, saturated
                                       # lamp heads with bloom, then the same sensor chain)
  compare_normalisations: [none, auto, clahe, blur_clahe]
                                       # illumination normalisations (pairvo.features.detect.Normalise) compared
                                       # on the real and derived sets: each set's frames streamed through
                                       # the feature stage once per method and scored against the ground
                                       # truth (the report's second Illumination table; the dataset's own
                                       # setting is always added; ~13-15 s a set on 2 shared cores); false = off
  model_from: all                      # which train scenario's models are scored on real data
  camera_height_m: 1.65                # the real clips' camera height above the road (KITTI's car, both clips)
lstm:                                  # overrides of configs/scenarios/<name>.yaml's train: section
  max_epochs: 40
seeds: [0]                             # training seeds: pairvo_lstm and the seeded baselines (deepvo, cnn_vo, cnn_bilstm_vo) are
                                       # trained once per seed (e.g. [0, 1, 2]: the "Spread over seeds" tables, mean ± std);
                                       # the other tables use the first seed's models; replaces lstm.seed and the baselines' seed
methods: [pairvo_lstm, pairvo_shipped, geometric, ground_plane, ground_plane_tracked, geometric_oracle, flow_speed, deepvo, cnn_vo, cnn_bilstm_vo]
                                       # pairvo_shipped: the shipped models (models/pretrained/<train>/, `make models`), scored
                                       # as they are, never retrained; a row is left out (with a note) where none matches the dataset
baselines: baselines                   # the baselines' own settings: a config name (configs/baselines.yaml) or a YAML path
turn_threshold_deg_s: 2.0              # a pair is "turning" when |ground-truth yaw change| / dt exceeds this (°/s), else
                                       # "straight" (the straight/turning table). 2 °/s sits above the ground truth's
                                       # per-pair yaw noise on straight road (KITTI 04: 99th percentile 1.1 °/s; the
                                       # 06 clip: at most 1.0 °/s) and below gentle curves; see README "Evaluating"
paired_routes: {}                      # {night test set: day test set} rendered along the same route, e.g.
                                       # {open_road_night: open_road}: adds the day → night table (the day set's
                                       # models on both); a pair whose sets are not both tested is left out
goals:                                 # the thresholds of the report's goals on each real clip (each of real.clips, a
                                       # pass or fail per clip; models from real.model_from); the other goals compare
                                       # the LSTM with the baselines
  real_drift_pct_max: 3.0              # final drift, anchored at the first GT pose, no alignment [% of distance]
  real_speed_rmse_mps_max: 1.0         # speed RMSE [m/s]
