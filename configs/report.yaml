# scenario-report --config configs/report.yaml --out DIR
# Every method on every scenario and on real KITTI: the generalization report.
features: outputs/demo/features        # Parquet dataset with train/val/test sequences of each scenario
runs: outputs/runs                     # trained models (reused when their fingerprint matches)
train_scenarios: [open_road, park, night, all]   # one model of each method per entry
test_scenarios: [open_road, park, night]         # synthetic test splits (the matrix's columns)
real:
  clip: ../shared/data/kitti/06-clip   # real KITTI 06, frames 0-50 (read in place, never copied)
  scale: 0.5                           # resized to the renderer's resolution (620x188 class)
  derived_night: true                  # also a darkened, gain-noised, blurred copy ("derived")
  model_from: all                      # which train scenario's models are scored on real data
  camera_height_m: 1.65                # the real clip's camera height above the road (KITTI's car)
lstm:                                  # overrides of configs/scenarios/<name>.yaml's train: section
  max_epochs: 40
methods: [pairvo_lstm, geometric, ground_plane, geometric_oracle, flow_speed, deepvo]
baselines: configs/baselines.yaml      # the baselines' own settings
