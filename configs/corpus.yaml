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
    max_epochs: 15                # guard (the corpus's validation curves bottom out by epoch 1-3)
    patience: 3                   # guard: epochs without improvement
    # the paper's threshold rule, on the validation loss over the untrained model's (the road-plane
    # rule's): stop once the model is 10 % below the rule. Chosen from the corpus's validation curves
    # (seed 0, ratio per epoch): park 0.04 0.026 0.019 0.020; night 0.85 1.47 1.32 1.38; open_road
    # 1.007 1.004 1.037 1.027 (never below the rule: its runs end by the patience guard and keep the rule)
    threshold_scale: initial
    threshold: 0.9
ship:
  seed: 0                         # whose weights ship (chosen before training: seed 0, not the best of three)
  to: models/pretrained
  names: [open_road, park, night, all]
  real_scales: [1.0, 0.5]           # every real clip of the report's real.clips (KITTI 06 and 01) through vo-infer's path
                                    # as recorded (1226x370, 1241x376) and halved: card key <set>/scale_<s>, e.g. kitti_06/scale_0.5
