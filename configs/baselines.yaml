# Baselines of the scenario report (pipelines/baselines). Every value here is the code's default;
# a key left out keeps its default, a baseline left out is not run. See each module's docstring.

# Classical monocular VO: the essential-matrix pose stored per pair; scale = training mean speed × dt.
# Flagged pairs (status != ok) carry the previous pair's rotation and direction (constant velocity).
geometric: {}

# The same with the step from the road-plane cue (pairs table: road_inv_d, the step in camera heights)
# × the camera height (the pair's camera_height column, else the caller's, e.g. report.yaml real:
# camera_height_m): a causal running median of the last road_window valid values; a pair without a
# valid plane keeps the previous step, and before the first one the training mean speed × dt is used.
ground_plane:
  road_window: 5                # valid road_inv_d values in the running median
  road_min_inliers: 8           # a road plane with fewer inliers is not used (8: the extractor's road.min_points)

# The same with the road cue fused with the scale carried through tracked points (features/carried_scale.py:
# the three-view relative scale of consecutive pairs predicts, the road cue corrects; pairs table
# road_step_fused), × the camera height; before the first road plane the training mean speed × dt.
ground_plane_tracked: {}

# The same with the ground-truth step length: "oracle scale", a reference, not a competitor.
geometric_oracle: {}

# Seed 000's feature-point regression: road-mask corners, LK flow, median normalised flow,
# speed = w · feature (no intercept), trailing rolling mean; trajectory along the stored direction.
flow_speed:
  road_polygon: [[0.35, 0.62], [0.65, 0.62], [0.95, 0.98], [0.05, 0.98]]  # (x, y) fractions of the image
  normalisation: ground_plane   # ground_plane: |f|/|p1-c| * fy/(y0-cy) (≈ t_z/h); radial: |f|/|p1-c| (the paper literally)
  derotate: true                # remove the flow of the stored rotation first (our addition, not in the paper)
  max_corners: 300
  quality_level: 0.005
  min_distance: 5
  block_size: 7
  blur_ksize: 3                 # Gaussian blur before detection and flow (the paper blurs); 0: none
  lk_win: 21
  lk_levels: 3
  fb_max_px: 1.0                # forward-backward LK check; <= 0 disables it
  min_below_horizon_px: 4.0
  min_points: 5                 # fewer good tracks: no feature, the previous speed is kept
  smooth_window: 5              # pairs in the trailing rolling mean (1: none)

# Seed 002's DeepVO-style CNN-LSTM, narrowed to train on the CPU in minutes.
deepvo:
  width: 160                    # frames downscaled (INTER_AREA) to width × height, grayscale, in [-0.5, 0.5]
  height: 48
  channels: [8, 16, 32, 32, 48, 48, 64, 64, 96]   # conv1, conv2, conv3, conv3_1, conv4, conv4_1, conv5, conv5_1, conv6
  conv_dropout: 0.1
  lstm_hidden: 64
  lstm_layers: 2
  lstm_dropout: 0.2
  kappa: 100.0                  # rotation weight of the MSE loss (DeepVO's)
  optimizer: adam               # adam | adagrad (the seed reproduction's)
  lr: 0.001
  weight_decay: 0.0
  grad_clip: 1.0
  epochs: 8                     # a few CPU minutes on the demo set (~600 train pairs); raise for the full run
  window: 8                     # pairs per training window (zero LSTM state at its start)
  stride: 4
  batch_size: 8
  seed: 0
  init_bias_to_mean: true       # head bias starts at the training mean motion (our addition)
  chunk: 64                     # pairs per forward pass at test time; the state is carried across chunks

# Seed 001's CNN-VO: deepvo's encoder, input and training (the same keys, one module: head none),
# no recurrence: conv features → Linear(fc_hidden) → LeakyReLU → Linear(6), each pair on its own.
# The lstm_* keys do not apply; window / stride / batch_size only group pairs for training.
cnn_vo:
  width: 160
  height: 48
  channels: [8, 16, 32, 32, 48, 48, 64, 64, 96]
  conv_dropout: 0.1
  fc_hidden: 64                 # the per-pair hidden layer
  kappa: 100.0
  optimizer: adam
  lr: 0.001
  weight_decay: 0.0
  grad_clip: 1.0
  epochs: 8
  window: 8
  stride: 4
  batch_size: 8
  seed: 0
  init_bias_to_mean: true
  chunk: 64

# Seed 001's CNN-BiLSTM-VO: deepvo's encoder, input and training with a bidirectional LSTM
# (lstm_hidden per direction, head bilstm). Offline, not streaming: at test time windows of `window`
# pairs at stride window // 2, each pair taken from the window where it is most central.
cnn_bilstm_vo:
  width: 160
  height: 48
  channels: [8, 16, 32, 32, 48, 48, 64, 64, 96]
  conv_dropout: 0.1
  lstm_hidden: 64
  lstm_layers: 2
  lstm_dropout: 0.2
  kappa: 100.0
  optimizer: adam
  lr: 0.001
  weight_decay: 0.0
  grad_clip: 1.0
  epochs: 8
  window: 8                     # also the test-time window (its centre half is kept)
  stride: 4
  batch_size: 8
  seed: 0
  init_bias_to_mean: true
  chunk: 64                     # unused: prediction is by windows
