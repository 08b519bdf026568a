# make models: the corpus the shipped models (models/pretrained/<name>/) learn from, end to end
# (pipelines/build_models.py): render -> extract features -> train every method on every train scenario
# with each seed and score it everywhere (the corpus report: outputs/corpus/report/report.html) -> ship.
# Every stage is keyed by fingerprint and reused, so an interrupted `make models` resumes where it stopped.
out: outputs/corpus               # synth/, features/, runs/, report/ go here
seed: 0                           # the render seed (scene seeds are drawn from scenario, split, index and this)
workers: 2
preset: sift                      # configs/extract/<preset>.yaml
synth:                            # per scenario 12 training sequences x 400 frames, 2 validation, 2 test
  # every sequence draws its camera mount (height 1.2-2.0 m, pitch +-3 deg, roll +-2 deg), its trajectory
  # (KITTI ground-truth windows or procedural), its traffic and its roadside clutter from its own seed
  # open_road train: each sequence draws its motion from its seed (pipelines/synth/config.py motion_mix):
  # seed 0 gives 6 drives, 2 stop-and-go (cars crossing ahead while it stands), 3 junction turns, 1 creep
  - {scenario: open_road, split: train, sequences: 12, frames: 400, overrides: {trajectory: {motion_mix: [[stop_and_go, 0.25], [drive, 0.55], [junction_turn, 0.1], [creep, 0.1]]}, scene: {crossing_cars_per_stop: 2.0}}}
  - {scenario: open_road, split: val,   sequences: 2,  frames: 400}
  - {scenario: open_road, split: test,  sequences: 2,  frames: 400}
  - {scenario: park,      split: train, sequences: 12, frames: 400}
  - {scenario: park,      split: val,   sequences: 2,  frames: 400}
  - {scenario: park,      split: test,  sequences: 2,  frames: 400}
  # night: each sequence also draws its light level between deep night (the preset's own photometry,
  # level 0) and dusk (level 1; pipelines/synth/config.py PhotometryConfig)
  - {scenario: night, split: train, sequences: 12, frames: 400, overrides: {photometry: {dusk_range: [0.0, 1.0]}}}
  - {scenario: night, split: val,   sequences: 2,  frames: 400, overrides: {photometry: {dusk_range: [0.0, 1.0]}}}
  - {scenario: night, split: test,  sequences: 2,  frames: 400, overrides: {photometry: {dusk_range: [0.0, 1.0]}}}
report: report                    # configs/report.yaml, with these replacements (its features and runs: this
report_overrides:                 # corpus's folders; its real: section, both real KITTI clips, as it is)
  seeds: [0, 1, 2]                # every trained method, every seed: the report gives mean +- std
  methods: [pairvo_lstm, ground_plane, ground_plane_tracked, geometric, geometric_oracle, flow_speed, deepvo]
  baselines: corpus_baselines     # configs/corpus_baselines.yaml: the baselines sized for this corpus
  lstm:                           # over configs/scenarios/<name>.yaml's train: section
    stride: 16                    # windows of 16 pairs side by side: 4,800 pairs a scenario make 300 windows
    max_epochs: 15                # guard
    patience: 3                   # guard: epochs without improvement; the corpus runs end here (8-15 epochs)
    # the threshold rule is the scenario configs' own (val_loss < 0.0005), which these runs never reach.
    # A threshold of 0.9 x the untrained model's loss (the previous value) stopped `all` and `park` after
    # one epoch, with the learned ratio unsettled: seeds 0 / 1 / 2 of `all` drifted 2.6 / 1.1 / 1.7 % on
    # the real 06 clip (half size), trained to the patience guard 1.5 / 1.1 / 1.1 %, and validation loss
    # on the renders halved (all 0.076 -> 0.037, park 0.020 -> 0.009, open_road 0.0016 -> 0.0008)
ship:
  seed: 0                         # whose weights ship (chosen before training: seed 0, not the best of three)
  to: models/pretrained
  names: [open_road, park, night, all]
  real_scales: [1.0, 0.5]           # every real clip of the report's real.clips (KITTI 06 and 01) through vo-infer's path
                                    # as recorded (1226x370, 1241x376) and halved: card key <set>/scale_<s>, e.g. kitti_06/scale_0.5
