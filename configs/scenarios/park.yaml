# train-lstm --scenario park: one LSTM motion model trained on the park scenario only.
# Every key can be overridden on the command line (see train-lstm --help).
scenario: park
train_scenarios: [park]
features: outputs/demo/features      # the Parquet dataset written by extract-features
preset: sift                         # ... with this preset (configs/extract/sift.yaml: normalise auto,
                                     # so night frames get CLAHE); train-lstm refuses another
runs: outputs/runs                   # run folders go here, named <scenario>-<fingerprint>
splits: {train: train, val: val}
tokens_per_pair: 128                 # token budget per pair (PSC inliers first, then Lowe-ratio rank)
camera_height_m: 1.65                 # m, for pairs whose source does not record its own (real footage; KITTI 1.65 m)
train:
  lr: 0.003                          # Adam, as in the paper
  kappa: 100.0                       # rotation weight of the loss (DeepVO's value)
  log_step_weight: 1.0               # log step-length error: unbiased scale from the noisy ground cue
  rule_deviation_weight: 0.06        # L1 on the learned log ratio to the road-plane rule: corrections
                                     # under ~3 % (a renderer's own cue bias) are not learned
  threshold: 0.0005                  # the paper's rule: stop once val_loss < threshold
  patience: 15                       # guard: epochs without improvement
  max_epochs: 80                     # guard
  monitor: val_loss
  window: 16
  stride: 4
  batch_size: 16
  seed: 0
  unreadable_frames: 0.0             # share of training frames read as unreadable (runs of 1-3): off; trained so,
                                     # the network still did not learn their rotation (benchmarks/README.md)
net: {}                              # MotionNet options (token_hidden, lstm_hidden, geometry_prior, …)
trainer: {}                          # any Lightning Trainer argument: accelerator, devices, strategy, num_nodes
