# scenario-report --config configs/report.yaml --out DIR
# Every method on every scenario and on real KITTI: the generalization report.
features: outputs/demo/features        # Parquet dataset with train/val/test sequences of each scenario
runs: outputs/runs                     # trained models (reused when their fingerprint matches)
train_scenarios: [open_road, park, night, all]   # one model of each method per entry
test_scenarios: [open_road, park, night]         # synthetic test splits (the matrix's columns)
real:
  clip: ../shared/data/kitti/06-clip   # real KITTI 06, frames 0-50 (read in place, never copied)
  scale: 0.5                           # resized to the renderer's resolution (620x188 class)
  derived_night: true                  # also derived-night copies ("derived"; pipelines.report.derived.NIGHT_VARIANTS):
                                       # true = both, false = none, or a list of names:
                                       # derived_night_dim (darkened, gain-noised, blurred) and
                                       # derived_night_lit (headlight cone, street-lamp pools, saturated
                                       # lamp heads with bloom, then the same sensor chain)
  compare_normalisations: [none, auto, clahe, blur_clahe]
                                       # illumination normalisations (features.detect.Normalise) compared
                                       # on the real and derived sets: each set's frames streamed through
                                       # the feature stage once per method and scored against the ground
                                       # truth (the report's second Illumination table; the dataset's own
                                       # setting is always added; ~30 s on 2 cores); false = off
  model_from: all                      # which train scenario's models are scored on real data
  camera_height_m: 1.65                # the real clip's camera height above the road (KITTI's car)
lstm:                                  # overrides of configs/scenarios/<name>.yaml's train: section
  max_epochs: 40
methods: [pairvo_lstm, geometric, ground_plane, geometric_oracle, flow_speed, deepvo, cnn_vo, cnn_bilstm_vo]
baselines: configs/baselines.yaml      # the baselines' own settings
turn_threshold_deg_s: 2.0              # a pair is "turning" when |ground-truth yaw change| / dt exceeds this (°/s), else
                                       # "straight" (the straight/turning table). 2 °/s sits above the ground truth's
                                       # per-pair yaw noise on straight road (KITTI 04: 99th percentile 1.1 °/s; the
                                       # 06 clip: at most 1.0 °/s) and below gentle curves; see README "Evaluating"
paired_routes: {}                      # {night test set: day test set} rendered along the same route, e.g.
                                       # {open_road_night: open_road}: adds the day → night table (the day set's
                                       # models on both); a pair whose sets are not both tested is left out
